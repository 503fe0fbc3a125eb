#include "layers/embeddings.hpp"

#include <cmath>

#include "core/ag_embedding.hpp"
#include "core/basic_ops.hpp"

namespace momp {

TokenEmbedding::Options TokenEmbedding::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "padding_index"});
  Options o;
  o.dim = node.require_size("dim");
  o.padding_index = (int)node.get_integer("padding_index", 1, -1, (long long)ConfigNode::kMaxSize);
  return o;
}

TokenEmbedding::TokenEmbedding(const Options& options, LayerBuild& build, const std::string& path)
    : SequenceLayer(path), options_(options), vocab_(build.src_vocab) {
  MOMP_REQUIRE(vocab_ > 0, ConfigError, path << ": the source vocabulary is empty (no data to size it from)");
  table_ = param(build, "weight", {vocab_, options.dim}, Init::xavier_uniform);
  if (options.padding_index >= 0) table_->zero_row = options.padding_index;
}

std::string TokenEmbedding::describe() const {
  return std::to_string(vocab_) + " x " + std::to_string(options_.dim) + ", padding " +
         std::to_string(options_.padding_index);
}

Var TokenEmbedding::forward(Tape& tape, const Var& ids, const SeqContext&) {
  return embedding(tape, ids.value(), table_->var, options_.padding_index);
}

PositionalEncoding::Options PositionalEncoding::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "dim", "max_len"});
  Options o;
  o.dim = node.require_size("dim");
  o.max_len = node.get_size("max_len", 2048);
  return o;
}

PositionalEncoding::PositionalEncoding(const Options& options, LayerBuild&, const std::string& path)
    : Layer(path), options_(options) {}

void PositionalEncoding::prepare(Device& device) {
  if (table_.defined()) return;
  const size_t d = options_.dim;
  // PT's table: pe[p, 2i] = sin(p * w_i), pe[p, 2i+1] = cos(p * w_i), w_i = 10000^(-2i/d).
  std::vector<float> pe(options_.max_len * d);
  for (size_t p = 0; p < options_.max_len; ++p)
    for (size_t i = 0; i < d; i += 2) {
      double w = std::exp(-(double)i * std::log(10000.0) / (double)d);
      pe[p * d + i] = (float)std::sin((double)p * w);
      if (i + 1 < d) pe[p * d + i + 1] = (float)std::cos((double)p * w);
    }
  table_ = Tensor::from_host(device, {options_.max_len, d}, pe);
}

Var PositionalEncoding::forward(Tape& tape, const Var& x, size_t offset) {
  MOMP_REQUIRE(x.value().rank() == 3 && x.shape()[2] == options_.dim, ShapeError,
               path() << ": input " << shape_str(x.shape()) << ", expected [B, T, " << options_.dim << "]");
  const size_t b = x.shape()[0], t = x.shape()[1], d = options_.dim;
  MOMP_REQUIRE(offset + t <= options_.max_len, ShapeError,
               path() << ": positions up to " << offset + t << " exceed max_len " << options_.max_len);
  prepare(tape.device());
  // x + pe[offset : offset+T] is a bias add over rows of length T*d (broadcast over B).
  Tensor rows = table_.slice(offset, offset + t).view({t * d});
  Tensor y = Tensor::empty(tape.device(), x.shape());
  bias_add(x.value().view({b, t * d}), rows, y.view({b, t * d}));
  return make_identity_grad_output(tape, y, x);
}

}  // namespace momp
