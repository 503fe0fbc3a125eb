// PT's pre-norm transformer decoder (SPEC 2.2): input + positional encoding, embedding dropout,
// N layers of h1 = x + Dropout(SelfAttn(LN(x))) (causal), h2 = CrossAttn(LN(h1), memory),
// out = FeedForward(Dropout(h2) + h1), and a final LayerNorm. Its output is r, the per-frame
// latent sign representation MOMP's experts and gating read.
#pragma once
#include "layers/transformer_encoder.hpp"

namespace momp {

class DecoderLayer : public Layer {
 public:
  DecoderLayer(const TransformerOptions& o, LayerBuild& build, const std::string& path);
  std::string type() const override { return "decoder_layer"; }
  Var forward(Tape& tape, const Var& x, const SeqContext& ctx);

 private:
  TransformerOptions options_;
  LayerNorm *self_norm_ = nullptr, *cross_norm_ = nullptr;
  MultiHeadAttention *self_attn_ = nullptr, *cross_attn_ = nullptr;
  FeedForward* ff_ = nullptr;
};

class TransformerDecoder : public SequenceLayer {
 public:
  static constexpr const char* kSummary = "pre-norm transformer decoder stack (causal, cross-attention)";
  struct Options {
    TransformerOptions t;
    static Options from_yaml(const ConfigNode& node) { return {TransformerOptions::from_yaml(node)}; }
  };
  TransformerDecoder(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "transformer_decoder"; }
  std::string describe() const override;
  /// x [B, T, hidden] embedded frames; ctx.lengths (frames), ctx.memory / memory_lengths.
  Var forward(Tape& tape, const Var& x, const SeqContext& ctx) override;
  const TransformerOptions& options() const { return options_.t; }

 private:
  Options options_;
  PositionalEncoding* pe_ = nullptr;
  std::vector<DecoderLayer*> layers_;
  LayerNorm* final_norm_ = nullptr;
};

}  // namespace momp
