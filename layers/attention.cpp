#include "layers/attention.hpp"

#include "core/ag_attention.hpp"

namespace momp {

MultiHeadAttention::Options MultiHeadAttention::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "heads", "dropout"});
  Options o;
  o.dim = node.require<unsigned long>("dim");
  o.heads = node.get<unsigned long>("heads", 1);
  o.dropout = node.get<float>("dropout", 0.0f);
  if (o.heads == 0 || o.dim % o.heads != 0)
    node.fail("heads", "dim " + std::to_string(o.dim) + " must be divisible by heads " + std::to_string(o.heads));
  return o;
}

MultiHeadAttention::MultiHeadAttention(const Options& o, LayerBuild& build, const std::string& path)
    : Layer(path), options_(o) {
  Linear::Options lin{o.dim, o.dim, true};
  q_ = child(std::make_unique<Linear>(lin, build, sub("q_layer")));
  k_ = child(std::make_unique<Linear>(lin, build, sub("k_layer")));
  v_ = child(std::make_unique<Linear>(lin, build, sub("v_layer")));
  out_ = child(std::make_unique<Linear>(lin, build, sub("output_layer")));
}

std::string MultiHeadAttention::describe() const {
  return "d " + std::to_string(options_.dim) + ", " + std::to_string(options_.heads) + " heads";
}

Var MultiHeadAttention::forward(Tape& tape, const Var& query, const Var& key_value,
                                AttentionOptions masks) {
  masks.heads = options_.heads;
  masks.dropout = options_.dropout;
  masks.scale = 0.0f;  // 1/sqrt(d/h), PT's scaling
  Var q = q_->forward(tape, query);
  Var k = k_->forward(tape, key_value);
  Var v = v_->forward(tape, key_value);
  return out_->forward(tape, attention(tape, q, k, v, masks));
}

MOMP_REGISTER_LAYER("multi_head_attention", MultiHeadAttention);

}  // namespace momp
