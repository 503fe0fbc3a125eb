#include "layers/pose_model.hpp"

#include "core/gemm.hpp"

namespace momp {

namespace {

/// The cached greedy step: the decoder's KV caches give r_t, the pose head's step (its own
/// caches) turns it into the next frame.
class CachedStepModel : public StepModel {
 public:
  CachedStepModel(PoseModel& model, MixtureRun run) : model_(model), run_(std::move(run)) {}
  size_t frame_size() const override { return model_.frame_size(); }
  void begin(Tape& tape, const ModelBatch& batch, size_t max_steps) override {
    frozen_.reset();
    decoder_ = model_.translation().start_decoding(tape, batch, max_steps);
    // The weights stay fixed until end(): each step GEMM transposes its weight once per decode.
    // Frozen after the encoder and the cross-attention keys, whose weights are used once here.
    frozen_ = std::make_unique<FrozenWeights>(tape.device(), parameter_storages(model_));
    head_ = model_.pose_head().start(tape.device(), batch.src.dim(0), max_steps);
  }
  Var step(Tape& tape, const Var& frame, size_t t) override {
    Var r = model_.translation().decode_step(tape, frame, *decoder_, t);
    last_ = Outputs();
    model_.pose_head().step(tape, r, head_.get(), run_, last_);
    return last_.get("frames");
  }
  const Outputs& last() const override { return last_; }
  void end() override {
    decoder_.reset();
    head_.reset();
    frozen_.reset();
  }

 private:
  PoseModel& model_;
  MixtureRun run_;
  std::unique_ptr<FrozenWeights> frozen_;
  std::unique_ptr<StepState> decoder_, head_;
  Outputs last_;
};

}  // namespace

PoseModel::Options PoseModel::Options::from_yaml(const ConfigNode& node, const Preset& preset) {
  node.check_keys({"type", "encoder", "decoder", "gaussian_noise", "noise_rate", "aux_head", "pose_head"});
  if (preset.pose_head.empty() && !node.has("pose_head"))
    node.fail("pose_head", "required for model type '" + preset.type + "'");
  return {preset, node};
}

PoseModel::PoseModel(const Options& options, const Args&, LayerBuild& build, const std::string& path)
    : Model(path), preset_(options.preset), frame_size_(build.frame_size) {
  const ConfigNode& m = options.model;
  translation_ = child(std::make_unique<TranslationNetwork>(m, build, path));
  const size_t d = translation_->hidden_size();
  const ConfigNode aux = m.child("aux_head");
  const bool no_aux =
      aux.defined() && !aux.is_map() && aux.yaml().IsScalar() && aux.yaml().Scalar() == "none";
  if (!no_aux && (aux.defined() || !preset_.aux_head.empty()))
    aux_head_ = child(build_layer_as<AuxHead>(aux, {d}, build, sub("aux_head"), preset_.aux_head));
  pose_head_ =
      child(build_layer_as<PoseHead>(m.child("pose_head"), {d}, build, sub("pose_head"), preset_.pose_head));
}

Outputs PoseModel::forward(Tape& tape, const ModelBatch& batch, const MixtureRun& run) {
  Outputs out;
  Var memory = translation_->encode(tape, batch);
  Var r = translation_->decode(tape, batch, memory);
  out.set("r", r);
  if (aux_head_) aux_head_->forward(tape, r, batch.trg_lengths, out);
  pose_head_->forward(tape, r, batch.trg_lengths, run, out);
  return out;
}

LossTerms PoseModel::losses(Tape& tape, const Outputs& out, const LossTargets& targets) {
  LossTerms terms;
  if (aux_head_) aux_head_->losses(tape, out, targets, terms);
  pose_head_->losses(tape, out, targets, terms);
  return terms;
}

std::unique_ptr<StepModel> PoseModel::step_model(const MixtureRun& run) {
  return std::make_unique<CachedStepModel>(*this, run);
}

// ---- the registered presets and build_model ----

namespace {

/// The registration of one preset under its type name.
LayerRegistrar<Model> register_preset(const PoseModel::Preset& preset, const std::string& summary) {
  return {preset.type,
          {summary, [preset](const ConfigNode& node, const Model::Args& args, LayerBuild& build,
                             const std::string& path) {
             return std::unique_ptr<Model>(
                 std::make_unique<PoseModel>(PoseModel::Options::from_yaml(node, preset), args, build, path));
           }}};
}

const LayerRegistrar<Model> register_pt =
    register_preset({"progressive_transformer", "linear", ""},
                    "Progressive Transformer: translation network + linear pose head");
const LayerRegistrar<Model> register_momp =
    register_preset({"momp", "motion_primitives", "ctc"},
                    "MOMP: translation network + CTC aux head + mixture of motion primitives");
const LayerRegistrar<Model> register_pose_model = register_preset(
    {"pose_model", "", ""}, "translation network + the pose_head (and aux_head) the config names");

}  // namespace

LayerBuild root_build(ParamGroups& groups, const ModelSizes& sizes) {
  LayerBuild build;
  build.groups = &groups;
  build.group = &groups.get("main");
  build.src_vocab = sizes.src_vocab;
  build.gloss_vocab = sizes.gloss_vocab;
  build.frame_size = sizes.frame_size;
  return build;
}

MemoryEstimate check_device_memory(const ConfigNode& model_section, const Layer& model,
                                   const ParamGroups& groups, const ModelSizes& sizes, const Device* device) {
  const MemoryEstimate memory = estimate_memory(model, groups, sizes.batch, sizes.length);
  if (device && memory.total() > (double)device->info().global_mem_bytes)
    model_section.fail(
        "", "the model needs about " + memory.describe() + " of device memory, more than the " +
                format_bytes((double)device->info().global_mem_bytes) + " of " + device->info().name +
                "; make it smaller (or lower training.batch_size, data.max_sent_length)");
  return memory;
}

BuiltModel build_model(const ConfigNode& model_section, const ModelSizes& sizes, Device* device,
                       uint64_t seed) {
  MOMP_CHECK(sizes.frame_size > 0, "build_model: the frame size is not set");
  BuiltModel built;
  built.groups = std::make_unique<ParamGroups>();
  LayerBuild build = root_build(*built.groups, sizes);
  built.model = build_layer_as<Model>(model_section, {}, build, "");
  built.memory = check_device_memory(model_section, *built.model, *built.groups, sizes, device);
  if (device) built.groups->finalize(*device, seed);
  return built;
}

}  // namespace momp
