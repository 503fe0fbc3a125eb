#include "layers/feed_forward.hpp"

#include "core/ag_noise.hpp"

namespace momp {

FeedForward::Options FeedForward::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "ff", "dropout", "pt_fixed_dropout"});
  Options o;
  o.dim = node.require_size("dim");
  o.ff = node.require_size("ff");
  o.dropout = node.get_dropout("dropout", 0.0f);
  o.pt_fixed_dropout = node.get<bool>("pt_fixed_dropout", false);
  return o;
}

FeedForward::FeedForward(const Options& o, LayerBuild& build, const std::string& path)
    : SequenceLayer(path), options_(o) {
  norm_ = child(std::make_unique<LayerNorm>(LayerNorm::Options{o.dim}, build, sub("layer_norm")));
  in_ = child(std::make_unique<Linear>(Linear::Options{o.dim, o.ff, true}, build, sub("linear_in")));
  out_ = child(std::make_unique<Linear>(Linear::Options{o.ff, o.dim, true}, build, sub("linear_out")));
}

std::string FeedForward::describe() const {
  return std::to_string(options_.dim) + " -> " + std::to_string(options_.ff) + " -> " +
         std::to_string(options_.dim) + ", dropout " + std::to_string(p()).substr(0, 4);
}

// The ReLU, and with dropout the identity the residual, are the GEMMs' epilogues
// (core/ag_linear.hpp): two launches fewer per call.
Var FeedForward::forward(Tape& tape, const Var& x, const SeqContext&) {
  Var h = dropout(tape, in_->forward(tape, norm_->pre_norm(tape, x), {nullptr, true}), p());
  if (skip_identity_dropout(tape, p())) return out_->forward(tape, h, {&x});
  return add(tape, x, dropout(tape, out_->forward(tape, h), p()));
}

}  // namespace momp
