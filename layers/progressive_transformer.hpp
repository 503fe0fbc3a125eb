// The Progressive Transformer (Saunders et al. 2020; SPEC 2): source embedding and encoder,
// a Linear(151 -> d) frame embedding with the counter, the causal decoder, and an output
// Linear(d -> 151) without bias. It is also MOMP's translation sub-network: decode() returns
// r, the decoder's final hidden state, which MOMP's mixture reads instead of the output head.
#pragma once
#include "layers/embeddings.hpp"
#include "layers/linear.hpp"
#include "layers/transformer_decoder.hpp"

namespace momp {

/// One padded batch on the device (DESIGN.md: lengths tensors, no != 0 masks).
struct ModelBatch {
  Tensor src;            ///< int32 [B, S] source ids (padded with <pad>)
  Tensor src_lengths;    ///< int32 [B]
  Tensor trg_input;      ///< [B, T, 151] frames 0..T-1 fed to the decoder (teacher forcing)
  Tensor trg_lengths;    ///< int32 [B] valid decoder positions
  Tensor noise_stds;     ///< [151] Gaussian-noise statistics (SPEC 2.5); undefined: no noise
};

/// The translation network shared by the PT baseline and MOMP.
class TranslationNetwork : public Layer {
 public:
  struct Options {
    TransformerOptions encoder, decoder;
    std::string encoder_type = "transformer_encoder", decoder_type = "transformer_decoder";
    bool gaussian_noise = false;
    float noise_rate = 5.0f;
    int padding_index = 1;
    /// Reads `encoder:` and `decoder:` sections and the noise keys of the model section.
    static Options from_yaml(const ConfigNode& model);
  };
  TranslationNetwork(const ConfigNode& model, LayerBuild& build, const std::string& path);
  std::string type() const override { return "translation_network"; }
  /// Encodes the source: [B, S, d_enc].
  Var encode(Tape& tape, const ModelBatch& batch);
  /// r = decoder(frame_embed(trg_input (+ noise when training)), memory): [B, T, d_dec].
  Var decode(Tape& tape, const ModelBatch& batch, const Var& memory);
  /// Inference: encodes the batch's source and builds the decoder caches for max_len positions.
  DecoderCache start_decoding(Tape& tape, const ModelBatch& batch, size_t max_len);
  /// r for input frames [B, Tn, F] at positions pos.. (cached decode(), no noise): [B, Tn, d].
  Var decode_step(Tape& tape, const Var& frames, DecoderCache& cache, size_t pos);
  size_t hidden_size() const { return options_.decoder.hidden_size; }
  const Options& options() const { return options_; }

 private:
  Options options_;
  TokenEmbedding* src_embed_ = nullptr;
  SequenceLayer* encoder_ = nullptr;
  Linear* trg_embed_ = nullptr;
  SequenceLayer* decoder_ = nullptr;
};

/// The PT baseline: the translation network plus its output head.
class ProgressiveTransformer : public Layer {
 public:
  static constexpr const char* kSummary = "Progressive Transformer (text/gloss to pose)";
  struct Options {
    ConfigNode model;  ///< the whole model: section; children read their own keys
    static Options from_yaml(const ConfigNode& node);
  };
  ProgressiveTransformer(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "progressive_transformer"; }
  /// Predicted frames 1..T for inputs 0..T-1: [B, T, 151].
  Var forward(Tape& tape, const ModelBatch& batch);
  /// Cached inference step: predicted frames for input frames [B, Tn, F] at positions pos..,
  /// the caches from translation().start_decoding(): [B, Tn, F].
  Var step(Tape& tape, const Var& frames, DecoderCache& cache, size_t pos);
  TranslationNetwork& translation() { return *translation_; }

 private:
  TranslationNetwork* translation_ = nullptr;
  Linear* output_ = nullptr;
};

}  // namespace momp
