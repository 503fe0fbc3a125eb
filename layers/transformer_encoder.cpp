#include "layers/transformer_encoder.hpp"

#include "core/ag_noise.hpp"

namespace momp {

TransformerOptions TransformerOptions::from_yaml(const ConfigNode& node,
                                                 const std::vector<std::string>& extra) {
  std::vector<std::string> keys = {
      "type",       "num_layers",          "num_heads", "hidden_size",         "ff_size", "dropout",
      "embeddings", "pt_fixed_ff_dropout", "causal",    "positional_encoding", "max_len"};
  keys.insert(keys.end(), extra.begin(), extra.end());
  node.check_keys(keys);
  TransformerOptions o;
  o.num_layers = node.get_size("num_layers", o.num_layers, 1, kMaxLayers);
  o.num_heads = node.get_size("num_heads", o.num_heads);
  o.hidden_size = node.get_size("hidden_size", o.hidden_size);
  o.ff_size = node.get_size("ff_size", o.ff_size);
  o.dropout = node.get_dropout("dropout", o.dropout);
  o.pt_fixed_ff_dropout = node.get<bool>("pt_fixed_ff_dropout", o.pt_fixed_ff_dropout);
  o.causal = node.get<bool>("causal", o.causal);
  o.positional_encoding = node.get<bool>("positional_encoding", o.positional_encoding);
  o.max_len = node.get_size("max_len", o.max_len);
  if (node.has("embeddings")) {
    ConfigNode emb = node.section("embeddings");
    emb.check_keys({"embedding_dim", "dropout"});
    o.embedding_dropout = emb.get_dropout("dropout", 0.0f);
    if (emb.has("embedding_dim") && emb.get_size("embedding_dim", 0) != o.hidden_size)
      emb.fail("embedding_dim", "must equal hidden_size " + std::to_string(o.hidden_size) +
                                    " (the embedding feeds the stack directly)");
  }
  if (o.hidden_size % o.num_heads != 0)
    node.fail("num_heads", "hidden_size " + std::to_string(o.hidden_size) +
                               " must be divisible by num_heads " + std::to_string(o.num_heads));
  return o;
}

EncoderLayer::EncoderLayer(const TransformerOptions& o, LayerBuild& build, const std::string& path)
    : Layer(path), options_(o) {
  norm_ = child(std::make_unique<LayerNorm>(LayerNorm::Options{o.hidden_size}, build, sub("layer_norm")));
  attn_ = child(std::make_unique<MultiHeadAttention>(
      MultiHeadAttention::Options{o.hidden_size, o.num_heads, o.dropout}, build, sub("self_attn")));
  ff_ = child(std::make_unique<FeedForward>(
      FeedForward::Options{o.hidden_size, o.ff_size, o.dropout, o.pt_fixed_ff_dropout}, build,
      sub("feed_forward")));
}

Var EncoderLayer::forward(Tape& tape, const Var& x, const SeqContext& ctx) {
  AttentionOptions masks;
  masks.causal = options_.causal;
  masks.key_lengths = ctx.lengths;
  masks.query_lengths = ctx.lengths;
  Var xn = norm_->forward(tape, x);
  Var h = add(tape, x, dropout(tape, attn_->forward(tape, xn, xn, masks), options_.dropout));
  return ff_->forward(tape, h);
}

TransformerEncoder::TransformerEncoder(const Options& options, const Args&, LayerBuild& build,
                                       const std::string& path)
    : SequenceEncoder(path), options_(options) {
  const TransformerOptions& o = options.t;
  if (o.positional_encoding)
    pe_ = child(std::make_unique<PositionalEncoding>(PositionalEncoding::Options{o.hidden_size, o.max_len},
                                                     build, sub("pe")));
  for (size_t i = 0; i < o.num_layers; ++i)
    layers_.push_back(child(std::make_unique<EncoderLayer>(o, build, sub("layers." + std::to_string(i)))));
  final_norm_ =
      child(std::make_unique<LayerNorm>(LayerNorm::Options{o.hidden_size}, build, sub("layer_norm")));
}

std::string TransformerEncoder::describe() const {
  const auto& o = options_.t;
  return std::to_string(o.num_layers) + " layers, d " + std::to_string(o.hidden_size) + ", " +
         std::to_string(o.num_heads) + " heads, ff " + std::to_string(o.ff_size) +
         (o.causal ? ", causal" : "");
}

Var TransformerEncoder::forward(Tape& tape, const Var& x, const SeqContext& ctx) {
  Var h = pe_ ? pe_->forward(tape, x) : x;
  h = dropout(tape, h, options_.t.embedding_dropout);
  for (EncoderLayer* layer : layers_) h = layer->forward(tape, h, ctx);
  return final_norm_->forward(tape, h);
}

MOMP_REGISTER_LAYER(SequenceEncoder, "transformer_encoder", TransformerEncoder);

}  // namespace momp
