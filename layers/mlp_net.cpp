#include "layers/mlp_net.hpp"

#include "core/ag_moe.hpp"
#include "core/ag_noise.hpp"

namespace momp {

GroupedMlp::Options GroupedMlp::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "hidden_size", "dropout"});
  Options o;
  o.hidden_size = node.get_size("hidden_size", o.hidden_size);
  o.dropout = node.get_dropout("dropout", o.dropout);
  return o;
}

GroupedMlp::GroupedMlp(const Options& o, const Args& args, LayerBuild& build, const std::string& path)
    : MixtureNetwork(path), options_(o), args_(args) {
  const size_t G = args.groups, h = o.hidden_size;
  w_in_ = param(build, "linear_in.weight", {G, h, args.input_size}, Init::xavier_uniform_stacked);
  b_in_ = param(build, "linear_in.bias", {G, h}, Init::zeros);
  w_out_ = param(build, "linear_out.weight", {G, args.output_size, h}, Init::xavier_uniform_stacked);
  b_out_ = param(build, "linear_out.bias", {G, args.output_size}, Init::zeros);
}

std::string GroupedMlp::describe() const {
  return std::to_string(args_.groups) + " x (" + std::to_string(args_.input_size) + " -> " +
         std::to_string(options_.hidden_size) + " ReLU -> " + std::to_string(args_.output_size) + ")";
}

Var GroupedMlp::forward(Tape& tape, const Var& r, const Tensor&, StepState*) {
  MOMP_REQUIRE(
      r.value().rank() == 3 && r.shape()[2] == args_.input_size, ShapeError,
      path() << ": input " << shape_str(r.shape()) << ", expected [B, T, " << args_.input_size << "]");
  Var h = grouped_linear(tape, r, w_in_->var, &b_in_->var, true);  // r shared by every group
  h = dropout(tape, relu(tape, h), options_.dropout);
  return grouped_linear(tape, h, w_out_->var, &b_out_->var, false);
}

MOMP_REGISTER_LAYER(MixtureNetwork, "mlp", GroupedMlp);

}  // namespace momp
