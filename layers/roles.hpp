// The roles a model part plays, each an interface that every type registered under it
// implements (docs/layers.md lists the types per role):
//   encoder          embedded source [B, S, d] -> memory [B, S, d]
//   decoder          embedded frames [B, T, d] + memory -> r [B, T, d], with a cached step
//   pose_head        r -> output frames [B, T, F] (+ what the head adds), its loss terms, a step
//   aux_head         r -> auxiliary outputs and loss terms (the CTC gloss head)
//   mixture_network  r -> G grouped outputs [B, T, G * out]: the K experts (G = K, out = F) or
//                    the gating network (G = 1, out = K) of the mixture pose head
// A role's Args are what the parent knows when it builds the part; everything else comes from
// the part's own YAML node.
#pragma once
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/losses.hpp"
#include "layers/sequence_layer.hpp"

namespace momp {

/// Upper bounds of the counts a model config gives (docs/layers.md, Option ranges): layers in
/// a stack and experts in a mixture. Widths and lengths are bounded by ConfigNode::kMaxSize.
inline constexpr size_t kMaxLayers = 256;
inline constexpr size_t kMaxExperts = 1024;

/// What a part keeps between cached decoding steps (attention keys and values, positions).
class StepState {
 public:
  virtual ~StepState() = default;
};

/// Named outputs of a forward pass: "frames" always, "r", "ctc_logits", "alpha", "choice", ...
class Outputs {
 public:
  void set(const std::string& name, Var v) { vars_[name] = std::move(v); }
  bool has(const std::string& name) const { return vars_.count(name) != 0; }
  /// The output called `name`; an Error listing the outputs there are when it is missing.
  const Var& get(const std::string& name) const;
  std::vector<std::string> names() const;

 private:
  std::map<std::string, Var> vars_;
};

/// Unweighted loss terms (one-element Vars) by name, in the order the parts added them; the
/// objective weights them by name (docs/layers.md, "Loss terms").
using LossTerms = std::vector<std::pair<std::string, Var>>;

/// The targets a loss term may read, and the loss options the objective chooses.
struct LossTargets {
  Tensor frames;              ///< [B, T, F]: frame t+1 for input t (what "frames" predicts)
  Tensor lengths;             ///< int32 [B]: valid frames
  Tensor gloss;               ///< int32 [B, G]: CTC targets (undefined without gloss data)
  Tensor gloss_lengths;       ///< int32 [B]
  RegLossOptions regression;  ///< the regression terms' kind, mask and normalisation
};

enum class MixtureMode { blend, sample, argmax };
MixtureMode parse_mixture_mode(const std::string& s);
const char* mixture_mode_name(MixtureMode m);

/// Per-call choices of a forward pass that training stages and decoding set. Heads without
/// such a choice ignore them (only the mixture of motion primitives reads them today).
struct MixtureRun {
  MixtureMode mode = MixtureMode::blend;
  float epsilon = 0.0f;             ///< uniform share over the unmasked experts
  std::vector<int> masked_experts;  ///< experts whose logit is -1e30 before the softmax
};

class SequenceEncoder : public SequenceLayer {
 public:
  static constexpr const char* kRole = "encoder";
  struct Args {};
  using SequenceLayer::SequenceLayer;
  /// Width of the memory (and of the embedded input).
  virtual size_t hidden_size() const = 0;
};

class SequenceDecoder : public SequenceLayer {
 public:
  static constexpr const char* kRole = "decoder";
  struct Args {};
  using SequenceLayer::SequenceLayer;
  virtual size_t hidden_size() const = 0;
  /// Inference only (the tape must not record): the state for decoding max_len positions over
  /// memory [B, S, d].
  virtual std::unique_ptr<StepState> start(Tape& tape, const Var& memory, const Tensor& memory_lengths,
                                           size_t max_len) = 0;
  /// Rows pos .. pos+Tn-1 of forward() for embedded frames x_new [B, Tn, d], positions 0 .. pos-1
  /// having gone through step() before.
  virtual Var step(Tape& tape, const Var& x_new, StepState& state, size_t pos) = 0;
};

class PoseHead : public Layer {
 public:
  static constexpr const char* kRole = "pose_head";
  struct Args {
    size_t input_size = 0;  ///< d of r
  };
  using Layer::Layer;
  /// r [B, T, d] -> outputs, at least "frames" [B, T, F] (what decoding feeds back).
  virtual void forward(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run,
                       Outputs& out) = 0;
  /// This head's loss terms on forward()'s outputs.
  virtual void losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) = 0;
  /// Cached decoding: the state for max_len positions. The default suits a head that maps
  /// each frame on its own: no state.
  virtual std::unique_ptr<StepState> start(Device&, size_t /*batch*/, size_t /*max_len*/) { return nullptr; }
  /// Frames for r_new [B, Tn, d] at the next positions; `out` gets "frames" and what the head
  /// adds. The default (per-frame heads) is forward() on the new positions.
  virtual void step(Tape& tape, const Var& r_new, StepState* /*state*/, const MixtureRun& run, Outputs& out) {
    forward(tape, r_new, Tensor(), run, out);
  }
  /// The run the head's options ask for (mode, epsilon, masked experts).
  virtual MixtureRun default_run() const { return {}; }
};

class AuxHead : public Layer {
 public:
  static constexpr const char* kRole = "aux_head";
  struct Args {
    size_t input_size = 0;  ///< d of r
  };
  using Layer::Layer;
  virtual void forward(Tape& tape, const Var& r, const Tensor& lengths, Outputs& out) = 0;
  virtual void losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) = 0;
};

class MixtureNetwork : public Layer {
 public:
  static constexpr const char* kRole = "mixture_network";
  struct Args {
    size_t groups = 1;       ///< networks side by side (K experts, or 1 gating network)
    size_t input_size = 0;   ///< d of r
    size_t output_size = 0;  ///< per group
  };
  using Layer::Layer;
  /// r [B, T, d] -> [B, T, groups * output_size] (group g at [g out, (g + 1) out)). With a
  /// state, r holds the next positions after those already stepped (inference only).
  virtual Var forward(Tape& tape, const Var& r, const Tensor& lengths, StepState* state = nullptr) = 0;
  /// The state for max_len positions of cached decoding (nullptr when none is needed).
  virtual std::unique_ptr<StepState> start(Device& device, size_t batch, size_t max_len) const = 0;
};

}  // namespace momp
