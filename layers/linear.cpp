#include "layers/linear.hpp"

#include "core/ag_linear.hpp"

namespace momp {

Linear::Options Linear::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "in", "out", "bias"});
  Options o;
  o.in = node.require_size("in");
  o.out = node.require_size("out");
  o.bias = node.get<bool>("bias", true);
  return o;
}

Linear::Linear(const Options& options, LayerBuild& build, const std::string& path)
    : SequenceLayer(path), options_(options) {
  weight_ = param(build, "weight", {options.out, options.in}, Init::xavier_uniform);
  if (options.bias) bias_ = param(build, "bias", {options.out}, Init::zeros);
}

std::string Linear::describe() const {
  return std::to_string(options_.in) + " -> " + std::to_string(options_.out) +
         (options_.bias ? ", bias" : ", no bias");
}

Var Linear::forward(Tape& tape, const Var& x, const SeqContext&) {
  return forward(tape, x, LinearEpilogue{});
}

Var Linear::forward(Tape& tape, const PreNormed& x, const LinearEpilogue& epilogue) {
  return linear(tape, x, weight_->var, bias_ ? &bias_->var : nullptr, epilogue);
}

}  // namespace momp
