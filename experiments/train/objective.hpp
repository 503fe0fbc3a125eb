// One training step's objective (docs/training.md, The objective): the model's named loss terms,
// weighted by `training.loss_weights`, summed over the terms the stage's plan keeps. Split from
// the trainer so tests can run single planned steps and look at the gradients.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "core/optim.hpp"
#include "experiments/eval/pose_batch.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/training_config.hpp"

namespace momp {

/// Sets requires_grad on every group: off for the plan's frozen groups and buffer groups, on for the rest.
/// Returns the active flags in ParamGroups order (Adam::step's selection).
std::vector<bool> apply_plan(ParamGroups& groups, const StepPlan& plan);

/// Every name in training.loss_weights must be a term the model produces (ConfigError naming
/// the key and the model's terms otherwise).
void check_loss_weights(const TrainingConfig& config, const LossTerms& terms);

struct StepForward {
  Outputs out;
  LossTerms terms;                 ///< every term the model produced, unweighted
  std::vector<bool> in_objective;  ///< per term: planned, with a non-zero weight
  Var total;                       ///< sum of weight * term over the objective
};

/// The objective of f.terms: f.in_objective and f.total from the config's weights and the plan's
/// skipped terms. Terms the plan skips that still carry a gradient enter with weight 0, so every
/// recorded backward gets a gradient (and stays exactly zero).
void weigh_terms(Tape& tape, const StepPlan& plan, const TrainingConfig& config, StepForward& f);

/// The forward pass and objective of one step on `batch` with the plan's run. Terms the plan
/// skips that still carry a gradient enter with weight 0, so every recorded backward gets a
/// gradient (and stays exactly zero). The tape's mode (training, recording, rng) is the
/// caller's.
StepForward forward_objective(Tape& tape, Model& model, const StepPlan& plan, const DeviceBatch& batch,
                              const TrainingConfig& config);

/// One training step's device work, as the trainer runs it (docs/training.md, The loop): the
/// plan applied to the groups, the tape in training mode with the RNG at (random_seed, step),
/// `forward` (fills out and terms), the objective (weigh_terms), `before_backward` (the
/// trainer's noise statistics and fault injection; may change the objective), backward, Adam
/// over the active groups, the NaN flag on the objective and the gradient norm, every gradient
/// zeroed. Enqueues only, never waits.
StepForward run_step(Tape& tape, ParamGroups& groups, Adam& adam, NonFiniteFlag& flag, const StepPlan& plan,
                     const TrainingConfig& config, uint64_t step,
                     const std::function<void(Tape&, StepForward&)>& forward,
                     const std::function<void(Tape&, StepForward&)>& before_backward = {});

/// run_step with forward_objective's forward of a pose model on `batch`.
StepForward run_train_step(Tape& tape, Model& model, ParamGroups& groups, Adam& adam, NonFiniteFlag& flag,
                           const StepPlan& plan, const DeviceBatch& batch, const TrainingConfig& config,
                           uint64_t step,
                           const std::function<void(Tape&, StepForward&)>& before_backward = {});

}  // namespace momp
