// MOMP's mixture of motion primitives as a pose head (registered as pose_head
// `motion_primitives`; docs/model.md, Motion primitives (experts), Gating network, Blending;
// docs/moe.md): K experts and a gating network, each a mixture network built by type from its
// own `expert:` / `gating:` section (`causal_transformer` by default, `mlp` for per-frame MLPs).
// The K experts are one network with K groups, so they run in the same launches whatever their
// type. Modes: blend (soft, eq. 6, with the weights (1 - eps) alpha + eps / K_active),
// sample (one expert per frame drawn from those weights, Philox-keyed, gradient only to the
// chosen expert), argmax. K_active counts the unmasked experts: a masked expert (logit ->
// -1e30) gets blend weight exactly 0 and is never chosen, whatever eps. The gating network's
// parameters go to their own group (`gating_group`, default "gating": its own learning rate,
// frozen in F steps). The balance and variance losses reach the gating network only, never r
// (a second gating pass on a constant r when r records gradients; see forward()).
#pragma once
#include <vector>

#include "layers/roles.hpp"

namespace momp {

class MotionPrimitives : public PoseHead {
 public:
  static constexpr const char* kSummary = "mixture of K motion-primitive experts blended by a gating network";
  struct Options {
    size_t num_experts = 8;
    ConfigNode expert, gating;  ///< the networks' sections (built by type)
    std::string gating_group = "gating";
    MixtureMode mode = MixtureMode::blend;  ///< default run
    float epsilon = 0.0f;                   ///< uniform share of the blend weights and of sample mode's draw
    std::vector<int> masked_experts;
    bool literal_eq9_eq10 = false;  ///< eq. 9/10 as printed (they cancel; docs/model.md)
    static Options from_yaml(const ConfigNode& node);
  };
  MotionPrimitives(const Options& options, const Args& args, LayerBuild& build, const std::string& path);
  std::string type() const override { return "motion_primitives"; }
  std::string describe() const override;

  /// Outputs "frames" (blended or selected, [B, T, F]), "alpha" [B, T, K] (the gating
  /// softmax, eps not mixed in; detached in sample and argmax modes and when the gating group is
  /// frozen), "experts" [B, T, K F] and, in sample / argmax mode, "choice" (int32 [B, T]). In
  /// blend mode with the gating group training and r recording gradients (the tape records and
  /// r needs a gradient), also "alpha_regularised": alpha's values from a second gating pass on
  /// a constant view of r (the same dropout masks), for the balance and variance losses; in
  /// every other case the gating network runs once. It runs without recording when its group is
  /// frozen or the mode is not blend, so it then records nothing. Sample mode takes one RNG op
  /// index from the tape.
  void forward(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run, Outputs& out) override;
  /// "regression" (frames), "balance" and "variance" (L_B, L_V over the valid frames, on
  /// "alpha_regularised" when forward() made it, else on "alpha").
  void losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) override;
  std::unique_ptr<StepState> start(Device& device, size_t batch, size_t max_len) override;
  void step(Tape& tape, const Var& r_new, StepState* state, const MixtureRun& run, Outputs& out) override;
  MixtureRun default_run() const override {
    return {options_.mode, options_.epsilon, options_.masked_experts};
  }

  const Options& options() const { return options_; }
  size_t frame_size() const { return frame_size_; }
  MixtureNetwork& experts() { return *experts_; }
  MixtureNetwork& gating() { return *gating_; }
  ParamGroup& gating_group() const { return *gating_group_; }

 private:
  /// The int32 [K] mask of run.masked_experts (cached per list), undefined when none is masked.
  Tensor mask(Device& device, const MixtureRun& run) const;
  Var gate(Tape& tape, const Var& logits, const MixtureRun& run) const;  ///< mask + softmax
  void combine(Tape& tape, const Var& ye, const Var& alpha, const MixtureRun& run, Outputs& out) const;
  Options options_;
  size_t frame_size_;
  ParamGroup* gating_group_;
  MixtureNetwork* experts_ = nullptr;
  MixtureNetwork* gating_ = nullptr;
  mutable std::vector<int> mask_list_;  ///< the masked list mask_ was built for
  mutable Tensor mask_;                 ///< int32 [K] on the device
};

}  // namespace momp
