#include "layers/transformer_decoder.hpp"

#include "core/ag_noise.hpp"

namespace momp {

DecoderLayer::DecoderLayer(const TransformerOptions& o, LayerBuild& build, const std::string& path)
    : Layer(path), options_(o) {
  MultiHeadAttention::Options att{o.hidden_size, o.num_heads, o.dropout};
  self_norm_ = child(std::make_unique<LayerNorm>(LayerNorm::Options{o.hidden_size}, build, sub("self_norm")));
  self_attn_ = child(std::make_unique<MultiHeadAttention>(att, build, sub("self_attn")));
  cross_norm_ =
      child(std::make_unique<LayerNorm>(LayerNorm::Options{o.hidden_size}, build, sub("cross_norm")));
  cross_attn_ = child(std::make_unique<MultiHeadAttention>(att, build, sub("cross_attn")));
  ff_ = child(std::make_unique<FeedForward>(
      FeedForward::Options{o.hidden_size, o.ff_size, o.dropout, o.pt_fixed_ff_dropout}, build,
      sub("feed_forward")));
}

Var DecoderLayer::forward(Tape& tape, const Var& x, const SeqContext& ctx) {
  MOMP_CHECK(ctx.memory.defined(), path() << ": a decoder layer needs the encoder memory");
  AttentionOptions self_masks;
  self_masks.causal = true;
  self_masks.key_lengths = ctx.lengths;
  self_masks.query_lengths = ctx.lengths;
  AttentionOptions cross_masks;
  cross_masks.key_lengths = ctx.memory_lengths;
  cross_masks.query_lengths = ctx.lengths;

  Var xn = self_norm_->forward(tape, x);
  Var h1 = add(tape, x, dropout(tape, self_attn_->forward(tape, xn, xn, self_masks), options_.dropout));
  Var h2 = cross_attn_->forward(tape, cross_norm_->forward(tape, h1), ctx.memory, cross_masks);
  return ff_->forward(tape, add(tape, dropout(tape, h2, options_.dropout), h1));
}

DecoderLayerCache DecoderLayer::start_cache(Tape& tape, const Var& memory, size_t max_len) {
  return {self_attn_->empty_cache(tape.device(), memory.shape()[0], max_len),
          cross_attn_->project(tape, memory)};
}

Var DecoderLayer::step(Tape& tape, const Var& x, const DecoderLayerCache& cache, size_t pos,
                       const Tensor& memory_lengths) {
  AttentionOptions cross_masks;
  cross_masks.key_lengths = memory_lengths;
  // forward()'s sublayers; the self-attention lengths mask is not needed: causality hides the
  // later positions, and every decoded position is a real query.
  // Decoding never trains, so dropout is the identity and the residuals are the output
  // Linears' epilogues.
  MOMP_CHECK(!tape.training(), path() << ": a decoding step runs in evaluation mode");
  // Each pre-norm runs inside the GEMMs that read it (LayerNorm::pre_norm): one launch fewer.
  Var h1 = self_attn_->forward_cached(tape, self_norm_->pre_norm(tape, x), cache.self, pos, &x);
  Var h = cross_attn_->forward_over(tape, cross_norm_->pre_norm(tape, h1), cache.cross, cross_masks, &h1);
  return ff_->forward(tape, h);
}

TransformerDecoder::TransformerDecoder(const Options& options, const Args&, LayerBuild& build,
                                       const std::string& path)
    : SequenceDecoder(path), options_(options) {
  const TransformerOptions& o = options.t;
  if (o.positional_encoding)
    pe_ = child(std::make_unique<PositionalEncoding>(PositionalEncoding::Options{o.hidden_size, o.max_len},
                                                     build, sub("pe")));
  for (size_t i = 0; i < o.num_layers; ++i)
    layers_.push_back(child(std::make_unique<DecoderLayer>(o, build, sub("layers." + std::to_string(i)))));
  final_norm_ =
      child(std::make_unique<LayerNorm>(LayerNorm::Options{o.hidden_size}, build, sub("layer_norm")));
}

std::string TransformerDecoder::describe() const {
  const auto& o = options_.t;
  return std::to_string(o.num_layers) + " layers, d " + std::to_string(o.hidden_size) + ", " +
         std::to_string(o.num_heads) + " heads, ff " + std::to_string(o.ff_size);
}

Var TransformerDecoder::forward(Tape& tape, const Var& x, const SeqContext& ctx) {
  Var h = pe_ ? pe_->forward(tape, x) : x;
  h = dropout(tape, h, options_.t.embedding_dropout);
  for (DecoderLayer* layer : layers_) h = layer->forward(tape, h, ctx);
  return final_norm_->forward(tape, h);
}

std::unique_ptr<StepState> TransformerDecoder::start(Tape& tape, const Var& memory,
                                                     const Tensor& memory_lengths, size_t max_len) {
  MOMP_CHECK(!tape.recording(), path() << ": cached decoding is inference-only (tape records)");
  auto state = std::make_unique<TransformerDecoderState>();
  state->memory_lengths = memory_lengths;
  state->max_len = max_len;
  for (DecoderLayer* layer : layers_) state->layers.push_back(layer->start_cache(tape, memory, max_len));
  if (pe_) pe_->prepare(tape.device());
  return state;
}

Var TransformerDecoder::step(Tape& tape, const Var& x_new, StepState& state, size_t pos) {
  auto* cache_ptr = dynamic_cast<TransformerDecoderState*>(&state);
  MOMP_CHECK(cache_ptr && cache_ptr->layers.size() == layers_.size(),
             path() << ": state built for another decoder");
  TransformerDecoderState& cache = *cache_ptr;
  Var h = pe_ ? pe_->forward(tape, x_new, pos) : x_new;
  h = dropout(tape, h, options_.t.embedding_dropout);
  for (size_t i = 0; i < layers_.size(); ++i)
    h = layers_[i]->step(tape, h, cache.layers[i], pos, cache.memory_lengths);
  return final_norm_->forward(tape, h);
}

MOMP_REGISTER_LAYER(SequenceDecoder, "transformer_decoder", TransformerDecoder);

}  // namespace momp
