#include "experiments/decode/momp_step.hpp"

#include "core/basic_ops.hpp"

namespace momp {

void CachedMompStepModel::begin(Tape& tape, const ModelBatch& batch, size_t max_steps) {
  decoder_ = model_.translation().start_decoding(tape, batch, max_steps);
  mixture_ = model_.mixture().start_cache(tape.device(), batch.src.dim(0), max_steps);
}

Var CachedMompStepModel::step(Tape& tape, const Var& frame, size_t t) {
  Var r = model_.translation().decode_step(tape, frame, decoder_, t);
  MixtureOutput out = model_.mixture().step(tape, r, mixture_, run_);
  last_alpha_ = out.alpha;
  return out.y;
}

void CachedMompStepModel::end() {
  decoder_ = {};
  mixture_ = {};
}

void PrefixMompStepModel::begin(Tape& tape, const ModelBatch& batch, size_t max_steps) {
  batch_ = ModelBatch{};
  batch_.src = batch.src;
  batch_.src_lengths = batch.src_lengths;
  prefix_ = Tensor::zeros(tape.device(), {batch.src.dim(0), max_steps, frame_size_});
}

Var PrefixMompStepModel::step(Tape& tape, const Var& frame, size_t t) {
  slice_backward(frame.value(), 1, t, prefix_);  // append the input frame at row t
  Tensor x = Tensor::empty(tape.device(), {prefix_.dim(0), t + 1, frame_size_});
  slice(prefix_, 1, 0, t + 1, x);
  batch_.trg_input = x;
  std::vector<int32_t> lengths(prefix_.dim(0), (int32_t)(t + 1));
  batch_.trg_lengths = Tensor::from_host_i32(tape.device(), {prefix_.dim(0)}, lengths);
  MompOutput out = model_.forward(tape, batch_, run_);
  return slice(tape, out.mixture.y, 1, t, t + 1);
}

}  // namespace momp
