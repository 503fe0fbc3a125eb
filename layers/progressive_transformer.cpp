#include "layers/progressive_transformer.hpp"

#include "core/ag_noise.hpp"

namespace momp {

TranslationNetwork::Options TranslationNetwork::Options::from_yaml(const ConfigNode& model) {
  Options o;
  ConfigNode enc = model.section("encoder"), dec = model.section("decoder");
  o.encoder = TransformerOptions::from_yaml(enc);
  o.decoder = TransformerOptions::from_yaml(dec);
  o.encoder_type = enc.get<std::string>("type", o.encoder_type);
  o.decoder_type = dec.get<std::string>("type", o.decoder_type);
  o.gaussian_noise = model.get<bool>("gaussian_noise", false);
  o.noise_rate = model.get<float>("noise_rate", 5.0f);
  if (o.encoder.hidden_size != o.decoder.hidden_size)
    dec.fail("hidden_size", "must equal encoder.hidden_size " + std::to_string(o.encoder.hidden_size) +
                                " (cross-attention reads the encoder output)");
  if (o.noise_rate < 0) model.fail("noise_rate", "must be >= 0");
  return o;
}

TranslationNetwork::TranslationNetwork(const ConfigNode& model, LayerBuild& build, const std::string& path)
    : Layer(path), options_(Options::from_yaml(model)) {
  const size_t d = options_.encoder.hidden_size;
  src_embed_ = child(std::make_unique<TokenEmbedding>(TokenEmbedding::Options{d, options_.padding_index},
                                                      build, sub("src_embed")));
  encoder_ = child(build_layer_as<SequenceLayer>(model.section("encoder"), build, sub("encoder"),
                                                 "transformer_encoder"));
  trg_embed_ = child(std::make_unique<Linear>(Linear::Options{build.frame_size, d, true}, build, sub("trg_embed")));
  decoder_ = child(build_layer_as<SequenceLayer>(model.section("decoder"), build, sub("decoder"),
                                                 "transformer_decoder"));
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
  // untouched, in training-mode passes only (SPEC 2.5).
  if (options_.gaussian_noise && tape.training() && batch.noise_stds.defined())
    frames = add_feature_noise(tape, frames, batch.noise_stds, options_.noise_rate, true);
  SeqContext ctx;
  ctx.lengths = batch.trg_lengths;
  ctx.memory = memory;
  ctx.memory_lengths = batch.src_lengths;
  return decoder_->forward(tape, trg_embed_->forward(tape, frames), ctx);
}

namespace {
TransformerDecoder& cached_decoder(SequenceLayer* decoder) {
  auto* d = dynamic_cast<TransformerDecoder*>(decoder);
  MOMP_CHECK(d, decoder->path() << ": decoder type " << decoder->type() << " has no cached step");
  return *d;
}
}  // namespace

DecoderCache TranslationNetwork::start_decoding(Tape& tape, const ModelBatch& batch, size_t max_len) {
  Var memory = encode(tape, batch);
  return cached_decoder(decoder_).start_cache(tape, memory, batch.src_lengths, max_len);
}

Var TranslationNetwork::decode_step(Tape& tape, const Var& frames, DecoderCache& cache, size_t pos) {
  return cached_decoder(decoder_).step(tape, trg_embed_->forward(tape, frames), cache, pos);
}

ProgressiveTransformer::Options ProgressiveTransformer::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "encoder", "decoder", "gaussian_noise", "noise_rate"});
  return Options{node};
}

ProgressiveTransformer::ProgressiveTransformer(const Options& options, LayerBuild& build,
                                               const std::string& path)
    : Layer(path) {
  translation_ = child(std::make_unique<TranslationNetwork>(options.model, build, path));
  output_ = child(std::make_unique<Linear>(Linear::Options{translation_->hidden_size(), build.frame_size, false},
                                           build, sub("output_layer")));
}

Var ProgressiveTransformer::forward(Tape& tape, const ModelBatch& batch) {
  Var memory = translation_->encode(tape, batch);
  return output_->forward(tape, translation_->decode(tape, batch, memory));
}

Var ProgressiveTransformer::step(Tape& tape, const Var& frames, DecoderCache& cache, size_t pos) {
  return output_->forward(tape, translation_->decode_step(tape, frames, cache, pos));
}

MOMP_REGISTER_LAYER("progressive_transformer", ProgressiveTransformer);

}  // namespace momp
