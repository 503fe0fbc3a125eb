#include "layers/sign_translator.hpp"

#include "core/ag_activation.hpp"
#include "core/ag_ops.hpp"
#include "layers/ctc_head.hpp"

namespace momp {

SignTranslator::Options SignTranslator::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "encoder", "decoder", "recognition_head", "label_smoothing"});
  Options o;
  o.model = node;
  o.label_smoothing = node.get_dropout("label_smoothing", 0.0f);  // a rate in [0, 1), as dropout
  return o;
}

SignTranslator::SignTranslator(const Options& options, const Args&, LayerBuild& build,
                               const std::string& path)
    : Layer(path), options_(options) {
  const ConfigNode& m = options.model;
  MOMP_CHECK(build.frame_size > 0, path << ": LayerBuild.frame_size is not set");
  std::unique_ptr<SequenceEncoder> encoder =
      build_layer_as<SequenceEncoder>(m.section("encoder"), {}, build, sub("encoder"), "transformer_encoder");
  const size_t d = encoder->hidden_size();
  frame_embed_ =
      child(std::make_unique<Linear>(Linear::Options{build.frame_size, d, true}, build, sub("frame_embed")));
  frame_norm_ =
      child(std::make_unique<MaskedBatchNorm>(MaskedBatchNorm::Options{d}, build, sub("frame_norm")));
  encoder_ = child(std::move(encoder));
  const ConfigNode rec = m.child("recognition_head");
  const bool none = rec.defined() && rec.yaml().IsScalar() && rec.yaml().Scalar() == "none";
  if (!none && (rec.defined() || build.gloss_vocab > 0))
    recognition_ = child(build_layer_as<AuxHead>(rec, {d}, build, sub("recognition_head"), "ctc"));
  text_embed_ = child(
      std::make_unique<TokenEmbedding>(TokenEmbedding::Options{d, text_pad_}, build, sub("text_embed")));
  text_norm_ = child(std::make_unique<MaskedBatchNorm>(MaskedBatchNorm::Options{d}, build, sub("text_norm")));
  ConfigNode dec = m.section("decoder");
  decoder_ = child(build_layer_as<SequenceDecoder>(dec, {}, build, sub("decoder"), "transformer_decoder"));
  if (decoder_->hidden_size() != d)
    dec.fail("hidden_size", "must equal encoder.hidden_size " + std::to_string(d) +
                                " (cross-attention reads the encoder output)");
  output_ = child(std::make_unique<Linear>(Linear::Options{d, build.src_vocab, false}, build, sub("output")));
}

std::string SignTranslator::describe() const {
  return std::string(recognition_ ? "glosses (CTC) and " : "") + "text, label smoothing " +
         std::to_string(options_.label_smoothing).substr(0, 4);
}

Var SignTranslator::encode(Tape& tape, const Tensor& frames, const Tensor& frame_lengths) {
  Var x = frame_embed_->forward(tape, Var::constant(frames));
  x = softsign(tape, frame_norm_->forward(tape, x, frame_lengths));
  SeqContext ctx;
  ctx.lengths = frame_lengths;
  return encoder_->forward(tape, x, ctx);
}

Var SignTranslator::gloss_logits(Tape& tape, const Var& memory) {
  if (!recognition_) return Var();
  Outputs out;
  recognition_->forward(tape, memory, Tensor(), out);
  return out.get("ctc_logits");
}

Var SignTranslator::text_logits(Tape& tape, const Var& memory, const Tensor& memory_lengths,
                                const Tensor& text_input, const Tensor& text_lengths) {
  Var y = text_embed_->forward(tape, Var::constant(text_input));
  y = softsign(tape, text_norm_->forward(tape, y, text_lengths));
  SeqContext ctx;
  ctx.lengths = text_lengths;
  ctx.memory = memory;
  ctx.memory_lengths = memory_lengths;
  return output_->forward(tape, decoder_->forward(tape, y, ctx));
}

Outputs SignTranslator::forward(Tape& tape, const TranslatorBatch& batch) {
  Outputs out;
  Var memory = encode(tape, batch.frames, batch.frame_lengths);
  out.set("memory", memory);
  if (recognition_) out.set("ctc_logits", gloss_logits(tape, memory));
  out.set("text_logits",
          text_logits(tape, memory, batch.frame_lengths, batch.text_input, batch.text_lengths));
  return out;
}

LossTerms SignTranslator::losses(Tape& tape, const Outputs& out, const TranslatorBatch& batch) {
  LossTerms terms;
  if (recognition_) {
    LossTargets targets;
    targets.lengths = batch.frame_lengths;
    targets.gloss = batch.gloss;
    targets.gloss_lengths = batch.gloss_lengths;
    recognition_->losses(tape, out, targets, terms);
  }
  CrossEntropyOptions ce;
  ce.ignore_index = text_pad_;
  ce.reduction = CeReduction::sum;
  ce.scale = 1.0f / (float)batch.text_target.dim(0);
  ce.label_smoothing = options_.label_smoothing;
  terms.emplace_back("translation", cross_entropy(tape, out.get("text_logits"), batch.text_target, ce));
  return terms;
}

bool is_translator(const ConfigNode& model_section) {
  const std::string type = model_section.get<std::string>("type", "");
  const auto range = layer_type_roles().equal_range(type);
  for (auto it = range.first; it != range.second; ++it)
    if (it->second == SignTranslator::kRole) return true;
  return false;
}

BuiltTranslator build_translator(const ConfigNode& model_section, const ModelSizes& sizes, Device* device,
                                 uint64_t seed) {
  MOMP_CHECK(sizes.frame_size > 0, "build_translator: the frame size is not set");
  BuiltTranslator built;
  built.groups = std::make_unique<ParamGroups>();
  LayerBuild build = root_build(*built.groups, sizes);
  built.model = build_layer_as<SignTranslator>(model_section, {}, build, "");
  built.memory = check_device_memory(model_section, *built.model, *built.groups, sizes, device);
  if (device) built.groups->finalize(*device, seed);
  return built;
}

MOMP_REGISTER_LAYER(SignTranslator, "sign_language_transformer", SignTranslator);

}  // namespace momp
