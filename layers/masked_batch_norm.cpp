#include "layers/masked_batch_norm.hpp"

#include "core/ag_batch_norm.hpp"

namespace momp {

MaskedBatchNorm::MaskedBatchNorm(const Options& options, LayerBuild& build, const std::string& path)
    : Layer(path), options_(options) {
  gain_ = param(build, "weight", {options.dim}, Init::ones);
  bias_ = param(build, "bias", {options.dim}, Init::zeros);
  LayerBuild stats = build.in_group(kStatsGroup);
  stats.group->set_trainable(false);
  running_mean_ = param(stats, "running_mean", {options.dim}, Init::zeros);
  running_var_ = param(stats, "running_var", {options.dim}, Init::ones);
}

Var MaskedBatchNorm::forward(Tape& tape, const Var& x, const Tensor& lengths) {
  const BatchNormStats running{running_mean_->var.value(), running_var_->var.value()};
  return masked_batch_norm(tape, x, lengths, gain_->var, bias_->var, running, options_.momentum,
                           options_.eps);
}

}  // namespace momp
