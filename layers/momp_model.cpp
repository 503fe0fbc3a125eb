#include "layers/momp_model.hpp"

namespace momp {

MompModel::Options MompModel::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "encoder", "decoder", "gaussian_noise", "noise_rate", "ctc_head", "mixture"});
  Options o{node};
  o.ctc_head = node.get<bool>("ctc_head", true);
  node.section("mixture");  // required: a clear error when it is missing
  return o;
}

MompModel::MompModel(const Options& options, LayerBuild& build, const std::string& path) : Layer(path) {
  translation_ = child(std::make_unique<TranslationNetwork>(options.model, build, path));
  const size_t d = translation_->hidden_size();
  if (options.ctc_head) {
    if (build.gloss_vocab == 0)
      options.model.fail("ctc_head", "needs gloss data (the CTC vocabulary is empty); set ctc_head: false for G2P");
    ctc_ = child(std::make_unique<Linear>(Linear::Options{d, build.gloss_vocab, true}, build, sub("ctc_head")));
  }
  ConfigNode mix = options.model.section("mixture");
  MotionPrimitives::Options mo = MotionPrimitives::Options::from_yaml(mix);
  if (mo.input_size != d)
    mix.fail("input_size", "must equal the decoder's hidden_size " + std::to_string(d) + " (the mixture reads r)");
  mixture_ = child(std::make_unique<MotionPrimitives>(mo, build, sub("mixture"), build.gating_group));
}

MompOutput MompModel::forward(Tape& tape, const ModelBatch& batch, const MixtureRun& run) {
  MompOutput out;
  Var memory = translation_->encode(tape, batch);
  out.r = translation_->decode(tape, batch, memory);
  if (ctc_) out.ctc_logits = ctc_->forward(tape, out.r);
  out.mixture = mixture_->run(tape, out.r, batch.trg_lengths, run);
  return out;
}

MOMP_REGISTER_LAYER("momp", MompModel);

}  // namespace momp
