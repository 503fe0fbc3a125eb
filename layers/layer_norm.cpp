#include "layers/layer_norm.hpp"

#include "core/ag_layer_norm.hpp"

namespace momp {

LayerNorm::Options LayerNorm::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "eps"});
  Options o;
  o.dim = node.require_size("dim");
  o.eps = (float)node.get_positive("eps", kLayerNormEps);
  if (!(o.eps > 0)) node.fail("eps", "must be positive");
  return o;
}

LayerNorm::LayerNorm(const Options& options, LayerBuild& build, const std::string& path)
    : SequenceLayer(path), options_(options) {
  gain_ = param(build, "weight", {options.dim}, Init::ones);
  bias_ = param(build, "bias", {options.dim}, Init::zeros);
}

Var LayerNorm::forward(Tape& tape, const Var& x, const SeqContext&) {
  return layer_norm(tape, x, gain_->var, bias_->var, options_.eps);
}

PreNormed LayerNorm::pre_norm(Tape& tape, const Var& x) {
  return momp::pre_norm(tape, x, gain_->var, bias_->var, options_.eps);
}

}  // namespace momp
