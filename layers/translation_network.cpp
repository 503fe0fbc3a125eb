#include "layers/translation_network.hpp"

#include "core/ag_noise.hpp"

namespace momp {

TranslationNetwork::Options TranslationNetwork::Options::from_yaml(const ConfigNode& model) {
  Options o;
  o.gaussian_noise = model.get<bool>("gaussian_noise", o.gaussian_noise);
  o.noise_rate = (float)model.get_weight("noise_rate", o.noise_rate);
  return o;
}

TranslationNetwork::TranslationNetwork(const ConfigNode& model, LayerBuild& build, const std::string& path)
    : Layer(path), options_(Options::from_yaml(model)) {
  MOMP_CHECK(build.frame_size > 0, path << ": LayerBuild.frame_size is not set");
  // The encoder is built first (its width sizes the embedding) and adopted second, so the
  // module tree reads in data-flow order.
  std::unique_ptr<SequenceEncoder> encoder = build_layer_as<SequenceEncoder>(
      model.section("encoder"), {}, build, sub("encoder"), "transformer_encoder");
  const size_t d = encoder->hidden_size();
  src_embed_ = child(std::make_unique<TokenEmbedding>(TokenEmbedding::Options{d, options_.padding_index},
                                                      build, sub("src_embed")));
  encoder_ = child(std::move(encoder));
  trg_embed_ =
      child(std::make_unique<Linear>(Linear::Options{build.frame_size, d, true}, build, sub("trg_embed")));
  ConfigNode dec = model.section("decoder");
  decoder_ = child(build_layer_as<SequenceDecoder>(dec, {}, build, sub("decoder"), "transformer_decoder"));
  if (decoder_->hidden_size() != d)
    dec.fail("hidden_size", "must equal encoder.hidden_size " + std::to_string(d) +
                                " (cross-attention reads the encoder output)");
}

Var TranslationNetwork::encode(Tape& tape, const ModelBatch& batch) {
  SeqContext ctx;
  ctx.lengths = batch.src_lengths;
  Var x = src_embed_->forward(tape, Var::constant(batch.src));
  return encoder_->forward(tape, x, ctx);
}

Var TranslationNetwork::decode(Tape& tape, const ModelBatch& batch, const Var& memory) {
  Var frames = Var::constant(batch.trg_input);
  // PT's augmentation: noise scaled per feature by last epoch's error statistics, counter
  // untouched, in training-mode passes only (docs/model.md, Gaussian noise).
  if (options_.gaussian_noise && tape.training() && batch.noise_stds.defined())
    frames = add_feature_noise(tape, frames, batch.noise_stds, options_.noise_rate, true);
  SeqContext ctx;
  ctx.lengths = batch.trg_lengths;
  ctx.memory = memory;
  ctx.memory_lengths = batch.src_lengths;
  return decoder_->forward(tape, trg_embed_->forward(tape, frames), ctx);
}

std::unique_ptr<StepState> TranslationNetwork::start_decoding(Tape& tape, const ModelBatch& batch,
                                                              size_t max_len) {
  Var memory = encode(tape, batch);
  return decoder_->start(tape, memory, batch.src_lengths, max_len);
}

Var TranslationNetwork::decode_step(Tape& tape, const Var& frames, StepState& state, size_t pos) {
  return decoder_->step(tape, trg_embed_->forward(tape, frames), state, pos);
}

}  // namespace momp
