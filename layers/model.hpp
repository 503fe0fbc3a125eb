// The one Model interface every caller uses (describe, decoding, benchmarks, tests, the
// trainer), and build_model, the one way to assemble a model from its YAML `model:` section.
// A model is a composition of registered parts (layers/roles.hpp); the registered model types
// are presets of that composition (layers/pose_model.hpp). No caller casts to a concrete model.
#pragma once
#include <memory>
#include <string>

#include "layers/roles.hpp"

namespace momp {

/// One padded batch on the device (lengths tensors, no != 0 masks).
struct ModelBatch {
  Tensor src;          ///< int32 [B, S] source ids (padded with <pad>)
  Tensor src_lengths;  ///< int32 [B]
  Tensor trg_input;    ///< [B, T, F] frames 0..T-1 fed to the decoder (teacher forcing)
  Tensor trg_lengths;  ///< int32 [B] valid decoder positions
  Tensor noise_stds;   ///< [F] Gaussian-noise statistics (docs/model.md); undefined: no noise
};

/// What the greedy loop needs from a model (experiments/eval/greedy.hpp). Inference only: the
/// tape does not record.
class StepModel {
 public:
  virtual ~StepModel() = default;
  /// Values per frame (the counter last).
  virtual size_t frame_size() const = 0;
  /// Encodes batch.src (src_lengths) and prepares the state for `max_steps` decoder positions.
  /// trg_input is not read here.
  virtual void begin(Tape& tape, const ModelBatch& batch, size_t max_steps) = 0;
  /// Input frames [B, 1, F] at decoder position t (t = 0, 1, ... in order after begin) -> the
  /// predicted next frames [B, 1, F]. Must not read the device back.
  virtual Var step(Tape& tape, const Var& frame, size_t t) = 0;
  /// The last step's outputs (frames and what the head adds, e.g. alpha).
  virtual const Outputs& last() const = 0;
  /// Releases the state.
  virtual void end() {}
};

class Model : public Layer {
 public:
  static constexpr const char* kRole = "model";
  struct Args {};
  using Layer::Layer;
  /// Teacher-forced forward: "frames" [B, T, F] (frame t+1 for input t), "r", and what the
  /// heads add ("ctc_logits", "alpha", "experts", "choice", ...).
  virtual Outputs forward(Tape& tape, const ModelBatch& batch, const MixtureRun& run) = 0;
  /// Every part's unweighted loss terms on forward()'s outputs.
  virtual LossTerms losses(Tape& tape, const Outputs& out, const LossTargets& targets) = 0;
  /// The cached greedy-decoding step (KV caches in every part that has them).
  virtual std::unique_ptr<StepModel> step_model(const MixtureRun& run) = 0;
  /// The run the config asks for.
  virtual MixtureRun default_run() const = 0;
  virtual size_t frame_size() const = 0;
};

/// Sizes that come from the data, never from constants.
struct ModelSizes {
  size_t src_vocab = 0;    ///< source vocabulary incl. specials
  size_t gloss_vocab = 0;  ///< CTC vocabulary incl. blank (0: no gloss data)
  size_t frame_size = 0;   ///< values per frame
  /// The shape of a step's batch for the memory estimate: sequences and positions (the
  /// longest source or target); 0 leaves the activations out of it.
  size_t batch = 0, length = 0;
};

struct BuiltModel {
  std::unique_ptr<ParamGroups> groups;  ///< named by the layers that own them ("main", "gating", ...)
  std::unique_ptr<Model> model;
  MemoryEstimate memory;  ///< what the model needs on the device (docs/training.md, Memory estimate)
};

/// The LayerBuild a model's root is built with: every group in `groups`, declarations into
/// "main" first, the data's sizes.
LayerBuild root_build(ParamGroups& groups, const ModelSizes& sizes);

/// Builds the model of a `model:` section. With a device the parameter groups are allocated and
/// initialised (group i from seed + i, in the order the layers created them), after checking
/// that the memory estimate fits the device's global memory: a ConfigError naming the model
/// section, the size it would need and the device's, before anything is allocated. Without a
/// device (describe) nothing is allocated.
/// The memory estimate of a built (not yet allocated) model for sizes.batch x sizes.length; with
/// a device, a ConfigError naming `model_section`, the size and the device's when it exceeds the
/// device's global memory. build_model and build_translator call it before they allocate.
MemoryEstimate check_device_memory(const ConfigNode& model_section, const Layer& model,
                                   const ParamGroups& groups, const ModelSizes& sizes, const Device* device);

BuiltModel build_model(const ConfigNode& model_section, const ModelSizes& sizes, Device* device = nullptr,
                       uint64_t seed = 1);

}  // namespace momp
