// Greedy decoding with per-layer KV caches (experiments/eval/greedy.hpp, docs/decoding.md):
// the cached step equals the full decoder on the growing prefix (PT's search.py way), both
// timing modes follow docs/model.md (Greedy decoding and stopping), free timing stops, caps and masks, and
// the gt loop never waits for the device.
#include <catch2/catch.hpp>

#include <cmath>

#include "core/ag_ops.hpp"
#include "core/basic_ops.hpp"
#include "tests/support/opcase.hpp"
#include "experiments/eval/greedy.hpp"
#include "tests/test_device.hpp"

using namespace momp;
using momp::test::test_device;

namespace {

constexpr size_t F = 151;

std::string tiny_pt_yaml() {
  std::string stack =
      "    num_layers: 2\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n    dropout: 0.1\n";
  return "model:\n  type: progressive_transformer\n  encoder:\n    type: transformer_encoder\n" + stack +
         "  decoder:\n    type: transformer_decoder\n" + stack;
}

struct TinyPT {
  BuiltModel built;
  Model* model = nullptr;
  explicit TinyPT(Device& d) {
    auto root = ConfigNode::load_string(tiny_pt_yaml(), "tiny.yaml");
    built = build_model(root.section("model"), {11, 0, F}, &d, 5);
    model = built.model.get();
  }
};

// Three sentences of different source and target lengths; frames random, counter i/N.
struct Sample {
  ModelBatch batch;
  std::vector<float> trg;  // host copy of trg_input
  size_t B = 3, S = 5, T = 7;
  std::vector<int32_t> trg_len{7, 3, 5};
  explicit Sample(Device& d) {
    batch.src = Tensor::from_host_i32(d, {B, S}, {4, 5, 6, 7, 3, 8, 9, 3, 1, 1, 10, 4, 5, 3, 1});
    batch.src_lengths = Tensor::from_host_i32(d, {B}, {5, 3, 4});
    HostRng rng(23);
    trg = rng.uniform_vector(B * T * F, -0.5, 0.5);
    for (size_t b = 0; b < B; ++b)
      for (size_t t = 0; t < T; ++t) {
        const bool valid = (int)t < trg_len[b];
        for (size_t f = 0; f < F; ++f) {
          float& v = trg[(b * T + t) * F + f];
          if (!valid)
            v = 0.0f;  // PT pads with all-zero frames
          else if (f == F - 1)
            v = (float)t / (float)(trg_len[b] + 1);
        }
      }
    batch.trg_input = Tensor::from_host(d, {B, T, F}, trg);
    batch.trg_lengths = Tensor::from_host_i32(d, {B}, trg_len);
  }
};

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  REQUIRE(a.size() == b.size());
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, (double)std::fabs(a[i] - b[i]));
  return m;
}

// PT's search.py greedy on the host side: the full model on the prefix ys, the last input
// frame's counter overwritten with the GT counter before each step, output [GT 0, preds].
std::vector<float> pt_greedy_reference(Device& d, Model& model, const Sample& s) {
  const size_t B = s.B, T = s.T;
  std::vector<float> ys_out(B * (T + 1) * F), ys(B * T * F);
  for (size_t b = 0; b < B; ++b)
    for (size_t f = 0; f < F; ++f) ys_out[(b * (T + 1)) * F + f] = ys[b * T * F + f] = s.trg[b * T * F + f];
  Tape tape(d);
  tape.set_recording(false);
  tape.set_training(false);
  for (size_t i = 0; i < T; ++i) {
    std::vector<float> prefix(B * (i + 1) * F);
    for (size_t b = 0; b < B; ++b) {
      ys[(b * T + i) * F + F - 1] = s.trg[(b * T + i) * F + F - 1];
      for (size_t t = 0; t <= i; ++t)
        for (size_t f = 0; f < F; ++f) prefix[(b * (i + 1) + t) * F + f] = ys[(b * T + t) * F + f];
    }
    ModelBatch mb;
    mb.src = s.batch.src;
    mb.src_lengths = s.batch.src_lengths;
    mb.trg_input = Tensor::from_host(d, {B, i + 1, F}, prefix);
    std::vector<float> out = model.forward(tape, mb, {}).get("frames").value().to_host();
    for (size_t b = 0; b < B; ++b)
      for (size_t f = 0; f < F; ++f) {
        const float v = out[(b * (i + 1) + i) * F + f];
        ys_out[(b * (T + 1) + i + 1) * F + f] = v;
        if (i + 1 < T) ys[(b * T + i + 1) * F + f] = v;
      }
  }
  return ys_out;
}

// A scripted model for the stopping rules: next frame = input frame + delta[b] (no reads),
// so sentence b's counter after k steps is k * delta[b, counter].
class RampStepModel : public StepModel {
 public:
  explicit RampStepModel(Tensor delta) : delta_(std::move(delta)) {}
  size_t frame_size() const override { return F; }
  void begin(Tape&, const ModelBatch&, size_t) override {}
  Var step(Tape& tape, const Var& frame, size_t) override {
    last_ = Outputs();
    last_.set("frames", add(tape, frame, Var::constant(delta_)));
    return last_.get("frames");
  }
  const Outputs& last() const override { return last_; }

 private:
  Tensor delta_;
  Outputs last_;
};

}  // namespace

TEST_CASE("a cached decoder step equals the full decoder on the prefix", "[decode]") {
  Device& d = test_device();
  TinyPT pt(d);
  Sample s(d);
  Tape tape(d);
  tape.set_recording(false);
  tape.set_training(false);
  ModelBatch full = s.batch;
  full.trg_lengths = Tensor();  // every row a real query, as the cached step assumes
  std::vector<float> want = pt.model->forward(tape, full, {}).get("frames").value().to_host();

  // Positions 0..2 in one step, then one position per step.
  std::unique_ptr<StepModel> cached = pt.model->step_model({});
  cached->begin(tape, s.batch, s.T);
  std::vector<float> got(s.B * s.T * F);
  size_t pos = 0;
  for (size_t n : {3, 1, 1, 1, 1}) {
    Tensor x = Tensor::empty(d, {s.B, n, F});
    slice(s.batch.trg_input, 1, pos, pos + n, x);
    std::vector<float> y = cached->step(tape, Var::constant(x), pos).value().to_host();
    for (size_t b = 0; b < s.B; ++b)
      for (size_t t = 0; t < n; ++t)
        for (size_t f = 0; f < F; ++f) got[(b * s.T + pos + t) * F + f] = y[(b * n + t) * F + f];
    pos += n;
  }
  CHECK(max_abs_diff(got, want) <= 1e-5);
  Tape recording(d);
  recording.set_training(false);
  CHECK_THROWS(cached->step(recording, Var::constant(s.batch.trg_input), 0));
}

TEST_CASE("gt greedy decoding is PT's search.py greedy, cached equals full-prefix", "[decode]") {
  Device& d = test_device();
  TinyPT pt(d);
  Sample s(d);
  GreedyOptions o;
  o.timing = Timing::gt;

  std::unique_ptr<StepModel> cached_model = pt.model->step_model({});
  StepModel& cached = *cached_model;
  PrefixStepModel prefix(*pt.model, {});
  GreedyResult rc = greedy_decode(cached, s.batch, o);
  GreedyResult rp = greedy_decode(prefix, s.batch, o);
  REQUIRE(rc.frames.shape() == Shape{s.B, s.T + 1, F});
  REQUIRE(rp.frames.shape() == Shape{s.B, s.T + 1, F});
  CHECK(rc.steps == s.T);
  std::vector<float> fc = rc.frames.to_host(), fp = rp.frames.to_host();
  CHECK(max_abs_diff(fc, fp) <= 1e-5);
  CHECK(max_abs_diff(fc, pt_greedy_reference(d, *pt.model, s)) <= 1e-5);
  for (size_t b = 0; b < s.B; ++b)
    for (size_t f = 0; f < F; ++f) CHECK(fc[b * (s.T + 1) * F + f] == s.trg[b * s.T * F + f]);
  CHECK(rc.lengths.to_host_i32() == std::vector<int32_t>{8, 4, 6});

  // The GT counters drive the timing: other counters change the output, other GT joints do not.
  std::vector<float> joints = s.trg, counters = s.trg;
  for (size_t b = 0; b < s.B; ++b)
    for (size_t t = 1; t < s.T; ++t) {
      joints[(b * s.T + t) * F] += 1.0f;
      counters[(b * s.T + t) * F + F - 1] += 0.25f;
    }
  ModelBatch other = s.batch;
  other.trg_input = Tensor::from_host(d, {s.B, s.T, F}, joints);
  CHECK(max_abs_diff(greedy_decode(cached, other, o).frames.to_host(), fc) == 0.0);
  other.trg_input = Tensor::from_host(d, {s.B, s.T, F}, counters);
  CHECK(max_abs_diff(greedy_decode(cached, other, o).frames.to_host(), fc) > 1e-4);

  // No host wait inside the gt loop.
  INFO("gt, cached: " << (double)rc.loop.launches / rc.steps << " launches and "
                      << (double)rc.loop.host_syncs / rc.steps << " host syncs per step");
  INFO("gt, full prefix: " << (double)rp.loop.launches / rp.steps << " launches and "
                           << (double)rp.loop.host_syncs / rp.steps << " host syncs per step");
  CHECK(rc.loop.host_syncs == 0);
  CHECK(rc.loop.copies_to_host == 0);
  CHECK(rc.loop.copies_to_device == 0);
  CHECK(rc.host_reads == 0);
  CHECK(rp.loop.host_syncs == 0);
  // Report the counts even when everything passes.
  WARN("gt cached: " << (double)rc.loop.launches / rc.steps << " launches/step, " << rc.loop.host_syncs
                     << " host syncs in the loop; full prefix: " << (double)rp.loop.launches / rp.steps
                     << " launches/step");
}

TEST_CASE("free greedy decoding: cached equals full-prefix, stops and masks", "[decode]") {
  Device& d = test_device();
  TinyPT pt(d);
  Sample s(d);
  std::unique_ptr<StepModel> cached_model = pt.model->step_model({});
  StepModel& cached = *cached_model;
  PrefixStepModel prefix(*pt.model, {});
  GreedyOptions o;
  o.timing = Timing::free;
  o.max_output_length = 12;
  o.stop_threshold = 1e30f;  // never: every sentence runs to the maximum
  GreedyResult never = greedy_decode(cached, s.batch, o);
  REQUIRE(never.frames.shape() == Shape{s.B, 13, F});
  CHECK(never.steps == 12);
  CHECK(never.lengths.to_host_i32() == std::vector<int32_t>{13, 13, 13});
  std::vector<float> fn = never.frames.to_host();
  CHECK(max_abs_diff(fn, greedy_decode(prefix, s.batch, o).frames.to_host()) <= 1e-5);

  // A threshold just under sentence 0's 4th predicted counter stops it by then.
  const float c4 = fn[(0 * 13 + 4) * F + F - 1];
  float highest = -1e30f;
  for (size_t b = 0; b < s.B; ++b)
    for (size_t t = 1; t < 13; ++t) highest = std::max(highest, fn[(b * 13 + t) * F + F - 1]);
  o.stop_threshold = c4 - 1e-4f;
  INFO("sentence 0's counter at frame 4: " << c4 << ", highest predicted counter " << highest);
  GreedyResult rc = greedy_decode(cached, s.batch, o);
  GreedyResult rp = greedy_decode(prefix, s.batch, o);
  std::vector<int32_t> len = rc.lengths.to_host_i32();
  CHECK(len == rp.lengths.to_host_i32());
  CHECK(len[0] <= 5);
  REQUIRE(rc.frames.shape() == rp.frames.shape());
  std::vector<float> fc = rc.frames.to_host();
  CHECK(max_abs_diff(fc, rp.frames.to_host()) <= 1e-5);
  const size_t rows = rc.frames.dim(1);
  for (size_t b = 0; b < s.B; ++b)
    for (size_t t = 0; t < rows; ++t) {
      double norm = 0;
      for (size_t f = 0; f < F; ++f) norm += std::fabs(fc[(b * rows + t) * F + f]);
      if ((int)t < len[b]) {
        CHECK(norm > 0);
        // Until it stops, a sentence's frames are the never-stopping run's.
        for (size_t f = 0; f < F; ++f)
          CHECK(std::fabs(fc[(b * rows + t) * F + f] - fn[(b * 13 + t) * F + f]) <= 1e-6);
      } else {
        CHECK(norm == 0);  // masked after its stop
      }
    }
  INFO("free, cached: " << (double)rc.loop.launches / rc.steps << " launches and "
                        << (double)rc.loop.host_syncs / rc.steps << " host syncs per step, " << rc.host_reads
                        << " reads");
  CHECK(rc.loop.host_syncs <= (rc.steps + o.sync_every - 1) / o.sync_every);
  WARN("free cached: " << (double)rc.loop.launches / rc.steps << " launches/step, " << rc.loop.host_syncs
                       << " host syncs over " << rc.steps << " steps (sync_every " << o.sync_every
                       << ") + 1 length read");
}

TEST_CASE("free timing: counter threshold, max_output_length, masking, BOS seed", "[decode]") {
  Device& d = test_device();
  const size_t B = 3;
  // Counter steps per sentence: 0.1 (stops after 10 frames), 0.25 (4), 0.04 (24); joint 0
  // steps by 1 so every row is recognisable.
  std::vector<float> delta(B * F, 0.0f);
  const float rate[B] = {0.1f, 0.25f, 0.04f};
  for (size_t b = 0; b < B; ++b) {
    delta[b * F] = 1.0f;
    delta[b * F + F - 1] = rate[b];
  }
  RampStepModel ramp(Tensor::from_host(d, {B, 1, F}, delta));
  std::vector<float> bos_host(F, 0.0f);
  bos_host[0] = 0.5f;
  Tensor bos = Tensor::from_host(d, {F}, bos_host);
  ModelBatch batch;  // no ground truth: BOS seed
  batch.src = Tensor::from_host_i32(d, {B, 2}, {4, 3, 5, 3, 6, 3});
  batch.src_lengths = Tensor::from_host_i32(d, {B}, {2, 2, 2});

  GreedyOptions o;
  o.timing = Timing::free;
  o.stop_threshold = free_running_threshold(10);  // 0.95
  CHECK(o.stop_threshold == Approx(0.95f));
  for (size_t max_len : {30, 20}) {
    for (size_t sync_every : {1, 8}) {
      o.max_output_length = max_len;
      o.sync_every = sync_every;
      GreedyResult r = greedy_decode(ramp, batch, o, bos);
      const std::vector<int32_t> want_len{11, 5, max_len == 30 ? 25 : 21};
      INFO("max_output_length " << max_len << ", sync_every " << sync_every);
      CHECK(r.lengths.to_host_i32() == want_len);
      REQUIRE(r.frames.shape() == Shape{B, (size_t)want_len[2], F});
      CHECK(r.steps <= max_len);
      CHECK(r.steps >= (size_t)want_len[2] - 1);
      CHECK(r.loop.host_syncs == r.host_reads - 1);  // the flags in the loop, the lengths after
      const size_t rows = want_len[2];
      std::vector<float> f = r.frames.to_host();
      for (size_t b = 0; b < B; ++b)
        for (size_t t = 0; t < rows; ++t) {
          const bool valid = (int)t < want_len[b];
          CHECK(f[(b * rows + t) * F] == Approx(valid ? 0.5 + t : 0.0));
          CHECK(f[(b * rows + t) * F + F - 1] == Approx(valid ? rate[b] * t : 0.0).margin(1e-5));
        }
    }
  }
  // Seeding from trg_input[:, 0] works the same as the BOS frame it holds.
  std::vector<float> trg(B * 2 * F, 0.0f);
  for (size_t b = 0; b < B; ++b) trg[b * 2 * F] = 0.5f;
  batch.trg_input = Tensor::from_host(d, {B, 2, F}, trg);
  o.max_output_length = 30;
  CHECK(greedy_decode(ramp, batch, o).lengths.to_host_i32() == std::vector<int32_t>{11, 5, 25});
  CHECK(parse_timing("gt") == Timing::gt);
  CHECK(parse_timing("free") == Timing::free);
  CHECK_THROWS(parse_timing("fast"));
}

// A step model whose step throws still gets end(): a decode's state (the cached model's frozen
// weights among it) never outlives the decode, so training after a failed one reads no stale copy.
TEST_CASE("greedy_decode ends the step model when a step throws", "[decode]") {
  Device& d = test_device();
  struct ThrowingStepModel : StepModel {
    size_t begins = 0, ends = 0;
    Outputs out;
    size_t frame_size() const override { return F; }
    void begin(Tape&, const ModelBatch&, size_t) override { ++begins; }
    Var step(Tape&, const Var& frame, size_t t) override {
      if (t == 2) throw Error("step 2 failed");
      out = Outputs();
      out.set("frames", frame);
      return frame;
    }
    const Outputs& last() const override { return out; }
    void end() override { ++ends; }
  } model;
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(d, {1, 2}, {4, 3});
  batch.src_lengths = Tensor::from_host_i32(d, {1}, {2});
  GreedyOptions o;
  o.timing = Timing::free;
  o.max_output_length = 5;
  CHECK_THROWS_WITH(greedy_decode(model, batch, o, Tensor::zeros(d, {F})), Catch::Contains("step 2 failed"));
  CHECK(model.begins == 1);
  CHECK(model.ends == 1);
}
