// Masked batch norm over the valid positions of [B, T, C] (SLT's MaskedNorm around
// BatchNorm1d; core/ag_batch_norm.hpp): gain 1 and bias 0 at init in the layer's group, the
// running statistics (mean 0, variance 1 at init) in the buffer group `batch_norm_stats`,
// which checkpoints keep and no optimizer steps (ParamGroup::set_trainable).
#pragma once
#include "core/batch_norm.hpp"
#include "layers/sequence_layer.hpp"

namespace momp {

class MaskedBatchNorm : public Layer {
 public:
  static constexpr const char* kStatsGroup = "batch_norm_stats";
  struct Options {
    size_t dim = 0;
    float momentum = kBatchNormMomentum;
    float eps = kBatchNormEps;
  };
  MaskedBatchNorm(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "masked_batch_norm"; }
  std::string describe() const override { return std::to_string(options_.dim); }
  /// x [B, T, C], int32 lengths [B]: batch statistics of the valid frames in training mode
  /// (updating the running ones), the running statistics in eval mode.
  Var forward(Tape& tape, const Var& x, const Tensor& lengths);

 private:
  Options options_;
  Param *gain_ = nullptr, *bias_ = nullptr, *running_mean_ = nullptr, *running_var_ = nullptr;
};

}  // namespace momp
