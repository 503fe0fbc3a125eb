#include "experiments/eval/greedy.hpp"

#include <algorithm>

#include "core/basic_ops.hpp"

namespace momp {

namespace {

constexpr size_t kLocal = 64;  // fixed local size of the per-sentence kernels (PoCL: one compile)

}  // namespace

const char* timing_name(Timing timing) { return timing == Timing::gt ? "gt" : "free"; }

Timing parse_timing(const std::string& name) {
  if (name == "gt") return Timing::gt;
  if (name == "free") return Timing::free;
  throw Error("unknown timing mode '" + name + "' (choices: gt, free)");
}

float free_running_threshold(size_t max_train_frames) {
  MOMP_CHECK(max_train_frames >= 1, "free_running_threshold: L_max must be >= 1");
  return (float)(1.0 - 1.0 / (2.0 * (double)max_train_frames));
}

void PrefixStepModel::begin(Tape& tape, const ModelBatch& batch, size_t max_steps) {
  batch_ = ModelBatch{};
  batch_.src = batch.src;
  batch_.src_lengths = batch.src_lengths;
  prefix_ = Tensor::zeros(tape.device(), {batch.src.dim(0), max_steps, model_.frame_size()});
}

Var PrefixStepModel::step(Tape& tape, const Var& frame, size_t t) {
  slice_backward(frame.value(), 1, t, prefix_);  // append the input frame at row t
  Tensor x = Tensor::empty(tape.device(), {prefix_.dim(0), t + 1, model_.frame_size()});
  slice(prefix_, 1, 0, t + 1, x);
  batch_.trg_input = x;  // every prefix row is a real query (no lengths), as in PT's loop
  Var out = model_.forward(tape, batch_, run_).get("frames");
  last_ = Outputs();
  last_.set("frames", slice(tape, out, 1, t, t + 1));
  return last_.get("frames");
}

GreedyResult greedy_decode(StepModel& model, const ModelBatch& batch, const GreedyOptions& o,
                           const Tensor& bos) {
  MOMP_CHECK(batch.src.defined() && batch.src.rank() == 2, "greedy_decode: batch.src must be [B, S]");
  Device& dev = batch.src.device();
  const size_t B = batch.src.dim(0), F = model.frame_size();
  const bool gt = o.timing == Timing::gt;
  const bool has_trg = batch.trg_input.defined();
  size_t T = 0;
  if (has_trg) {
    check_shape("greedy_decode", "trg_input", batch.trg_input, {B, batch.trg_input.dim(1), F});
    T = batch.trg_input.dim(1);
  }
  if (gt)
    MOMP_CHECK(has_trg && T >= 1 && batch.trg_lengths.defined(),
               "greedy_decode: gt timing needs trg_input (at least one frame) and trg_lengths");
  else
    MOMP_CHECK(has_trg || bos.defined(), "greedy_decode: free timing needs trg_input or a BOS frame");
  if (!has_trg) check_shape("greedy_decode", "bos", bos, {F});
  const size_t max_steps = gt ? T : o.max_output_length;
  MOMP_CHECK(max_steps >= 1, "greedy_decode: max_output_length must be >= 1");
  MOMP_CHECK(o.sync_every >= 1, "greedy_decode: sync_every must be >= 1");

  Tape tape(dev);
  tape.set_recording(false);
  tape.set_training(false);
  model.begin(tape, batch, max_steps);

  // Seed row: GT frame 0 (counter 0) or the BOS frame broadcast (source stride 0).
  const size_t R = max_steps + 1;
  Tensor out = Tensor::empty(dev, {B, R, F});
  Tensor in = Tensor::empty(dev, {B, 1, F});
  const Tensor& seed = has_trg ? batch.trg_input : bos;
  const size_t seed_stride = has_trg ? T * F : 0;
  copy_block(seed, seed_stride, in, F, B, F);
  copy_block(seed, seed_stride, out, R * F, B, F);
  Tensor alive = Tensor::empty(dev, {B}, DType::i32), lengths = Tensor::empty(dev, {B}, DType::i32);
  dev.kernel("decode", "decode_init")
      .launch(Range(B), Range(kLocal), (unsigned)B, gt ? 1 : 0, gt ? batch.trg_lengths : alive, alive,
              lengths);

  GreedyResult r;
  const DeviceCounters before = dev.counters();
  Kernel gt_step = gt ? dev.kernel("decode", "decode_gt_step") : Kernel();
  Kernel free_step = gt ? Kernel() : dev.kernel("decode", "decode_free_step");
  // end() on every way out: a decode's state (its caches, its frozen weights) never outlives it.
  try {
    for (size_t i = 0; i < max_steps; ++i) {
      Var pred = model.step(tape, Var::constant(in), i);
      check_shape("greedy_decode", "the model's step output", pred.value(), {B, 1, F});
      if (gt) {
        gt_step.launch(Range(F, B), Range(kLocal, 1), (unsigned)B, (unsigned)F, (unsigned)i, pred.value(),
                       batch.trg_input, (unsigned)T, in, out, (unsigned)R);
      } else {
        free_step.launch(Range(B), Range(kLocal), (unsigned)B, (unsigned)F, (unsigned)i, o.stop_threshold,
                         pred.value(), in, out, (unsigned)R, alive, lengths);
      }
      r.steps = i + 1;
      // Free timing: the only read inside the loop, B int32 flags every sync_every steps.
      // Finished sentences are masked on the device, so a late read changes no output.
      if (!gt && r.steps % o.sync_every == 0 && r.steps < max_steps) {
        std::vector<int32_t> flags = alive.to_host_i32();
        ++r.host_reads;
        if (std::none_of(flags.begin(), flags.end(), [](int32_t a) { return a != 0; })) break;
      }
    }
  } catch (...) {
    model.end();
    throw;
  }
  r.loop = counters_since(dev.counters(), before);
  model.end();

  size_t rows = R;
  if (!gt) {
    // One read of the lengths after the loop trims the output to the longest sentence.
    std::vector<int32_t> len = lengths.to_host_i32();
    ++r.host_reads;
    rows = (size_t)*std::max_element(len.begin(), len.end());
  }
  if (rows < R) {
    r.frames = Tensor::empty(dev, {B, rows, F});
    slice(out, 1, 0, rows, r.frames);
  } else {
    r.frames = out;
  }
  r.lengths = lengths;
  return r;
}

void AlphaRecorder::begin(Tape& tape, const ModelBatch& batch, size_t max_steps) {
  inner_.begin(tape, batch, max_steps);
  max_steps_ = max_steps;
  alpha_ = Tensor();
}

Var AlphaRecorder::step(Tape& tape, const Var& frame, size_t t) {
  Var next = inner_.step(tape, frame, t);
  if (inner_.last().has("alpha")) {
    const Tensor& a = inner_.last().get("alpha").value();  // [B, 1, K]
    if (!alpha_.defined()) alpha_ = Tensor::zeros(tape.device(), {a.dim(0), max_steps_, a.dim(2)});
    slice_backward(a, 1, t, alpha_);
  }
  return next;
}

}  // namespace momp
