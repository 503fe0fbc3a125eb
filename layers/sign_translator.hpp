// The back-translation evaluator (docs/evaluation.md): Sign Language Transformers (Camgoz et
// al., CVPR 2020; the neccam/slt code) on skeleton frames, composed from the framework's own
// registered parts. Produced poses are read back into text with it, so a pose model is scored
// by BLEU and ROUGE against its source sentence:
//   frames [B, T, 150] -> Linear(150 -> d) -> masked batch norm -> Softsign -> `encoder:`
//   encoder output -> `recognition_head:` (ctc: per-frame gloss logits, CTC loss "ctc")
//   <s> w_1 .. w_n -> token embedding -> masked batch norm -> Softsign -> `decoder:` (causal,
//   cross-attention to the encoder output) -> Linear(d -> text vocabulary, no bias) ->
//   cross-entropy "translation" against w_1 .. w_n </s> (summed over tokens, divided by the
//   number of sequences as SLT; label smoothing optional)
// Registered as the translator `sign_language_transformer`; the trainer trains it like any
// model (a config whose model type is a translator is a back-translation run).
#pragma once
#include "layers/embeddings.hpp"
#include "layers/linear.hpp"
#include "layers/masked_batch_norm.hpp"
#include "layers/model.hpp"

namespace momp {

/// One padded back-translation batch on the device.
struct TranslatorBatch {
  Tensor frames;         ///< [B, T, F] joint values (the counter dropped)
  Tensor frame_lengths;  ///< int32 [B]
  Tensor text_input;     ///< int32 [B, L]: <s> w_1 .. w_n, then <pad>
  Tensor text_target;    ///< int32 [B, L]: w_1 .. w_n </s>, then <pad>
  Tensor text_lengths;   ///< int32 [B]: n + 1
  Tensor gloss;          ///< int32 [B, G]: CTC targets (undefined without gloss data)
  Tensor gloss_lengths;  ///< int32 [B]
};

class SignTranslator : public Layer {
 public:
  static constexpr const char* kRole = "translator";
  static constexpr const char* kSummary =
      "Sign Language Transformer: skeleton frames -> glosses (CTC) and text (decoder)";
  struct Args {};
  struct Options {
    ConfigNode model;              ///< the model: section (encoder:, decoder:, recognition_head:)
    float label_smoothing = 0.0f;  ///< of the translation cross-entropy, in [0, 1)
    static Options from_yaml(const ConfigNode& node);
  };
  /// Sizes: build.src_vocab is the text vocabulary (the output), build.gloss_vocab the CTC
  /// vocabulary, build.frame_size the values per input frame.
  SignTranslator(const Options& options, const Args& args, LayerBuild& build, const std::string& path);
  std::string type() const override { return "sign_language_transformer"; }
  std::string describe() const override;

  /// Teacher-forced forward: "memory" [B, T, d], "ctc_logits" [B, T, V_gloss] (with a
  /// recognition head), "text_logits" [B, L, V_text].
  Outputs forward(Tape& tape, const TranslatorBatch& batch);
  /// "ctc" (with a recognition head) and "translation", unweighted.
  LossTerms losses(Tape& tape, const Outputs& out, const TranslatorBatch& batch);

  /// The encoder output [B, T, d] of frames [B, T, F].
  Var encode(Tape& tape, const Tensor& frames, const Tensor& frame_lengths);
  /// Per-frame gloss logits of the encoder output; undefined without a recognition head.
  Var gloss_logits(Tape& tape, const Var& memory);
  /// Text logits [B, L, V_text] for the decoder inputs text_input [B, L] (<s> first).
  Var text_logits(Tape& tape, const Var& memory, const Tensor& memory_lengths, const Tensor& text_input,
                  const Tensor& text_lengths);
  bool has_recognition() const { return recognition_ != nullptr; }

 private:
  Options options_;
  Linear* frame_embed_ = nullptr;
  MaskedBatchNorm* frame_norm_ = nullptr;
  SequenceEncoder* encoder_ = nullptr;
  AuxHead* recognition_ = nullptr;
  TokenEmbedding* text_embed_ = nullptr;
  MaskedBatchNorm* text_norm_ = nullptr;
  SequenceDecoder* decoder_ = nullptr;
  Linear* output_ = nullptr;
  int text_pad_ = 1;
};

/// Whether a model: section's type is a registered translator (else a pose model).
bool is_translator(const ConfigNode& model_section);

struct BuiltTranslator {
  std::unique_ptr<ParamGroups> groups;
  std::unique_ptr<SignTranslator> model;
  MemoryEstimate memory;  ///< as BuiltModel's: refused before allocation when it exceeds the device
};

/// Builds the translator of a `model:` section, as build_model builds a pose model: sizes.src_vocab
/// is the text vocabulary, sizes.frame_size the input values per frame.
BuiltTranslator build_translator(const ConfigNode& model_section, const ModelSizes& sizes,
                                 Device* device = nullptr, uint64_t seed = 1);

}  // namespace momp
