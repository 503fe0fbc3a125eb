#include "experiments/train/objective.hpp"

#include "core/ag_ops.hpp"

namespace momp {

std::vector<bool> apply_plan(ParamGroups& groups, const StepPlan& plan) {
  std::vector<bool> active;
  for (const auto& g : groups.all()) {
    const bool on = plan.frozen_groups.count(g->name()) == 0 && g->trainable();
    g->set_requires_grad(on);
    active.push_back(on);
  }
  for (const auto& name : plan.frozen_groups)
    MOMP_CHECK(groups.find(name), "stage plan freezes the unknown parameter group '" << name << "'");
  return active;
}

void check_loss_weights(const TrainingConfig& config, const LossTerms& terms) {
  for (const auto& [name, weight] : config.loss_weights) {
    bool found = false;
    std::string produced;
    for (const auto& t : terms) {
      found = found || t.first == name;
      produced += (produced.empty() ? "" : ", ") + t.first;
    }
    (void)weight;
    if (!found)
      config.loss_weights_node.fail(name,
                                    "no loss term of this model has this name (its terms: " + produced + ")");
  }
}

void weigh_terms(Tape& tape, const StepPlan& plan, const TrainingConfig& config, StepForward& f) {
  for (const auto& [name, term] : f.terms) {
    const double planned = plan.skipped_terms.count(name) ? 0.0 : config.weight_of(name);
    f.in_objective.push_back(planned != 0.0);
    if (planned == 0.0 && !term.requires_grad()) continue;
    Var weighted = planned == 1.0 ? term : scale(tape, term, (float)planned);
    f.total = f.total.defined() ? add(tape, f.total, weighted) : weighted;
  }
  MOMP_REQUIRE(f.total.defined(), ConfigError,
               "training: step plan '" << plan.phase << "' leaves no loss term with a non-zero weight");
}

namespace {
void pose_forward(Tape& tape, Model& model, const StepPlan& plan, const DeviceBatch& batch,
                  const TrainingConfig& config, StepForward& f) {
  f.out = model.forward(tape, batch.model, plan.run);
  LossTargets targets = batch.targets;
  targets.regression = config.regression;
  f.terms = model.losses(tape, f.out, targets);
}
}  // namespace

StepForward forward_objective(Tape& tape, Model& model, const StepPlan& plan, const DeviceBatch& batch,
                              const TrainingConfig& config) {
  StepForward f;
  pose_forward(tape, model, plan, batch, config, f);
  weigh_terms(tape, plan, config, f);
  return f;
}

StepForward run_step(Tape& tape, ParamGroups& groups, Adam& adam, NonFiniteFlag& flag, const StepPlan& plan,
                     const TrainingConfig& config, uint64_t step,
                     const std::function<void(Tape&, StepForward&)>& forward,
                     const std::function<void(Tape&, StepForward&)>& before_backward) {
  const std::vector<bool> active = apply_plan(groups, plan);
  tape.set_training(true);
  tape.set_recording(true);
  tape.set_rng(config.random_seed, step);
  StepForward f;
  forward(tape, f);
  weigh_terms(tape, plan, config, f);
  if (before_backward) before_backward(tape, f);
  tape.backward(f.total);
  adam.step(active);
  flag.check((int64_t)step, f.total.value(), &adam.grad_norm());
  adam.zero_grad();
  return f;
}

StepForward run_train_step(Tape& tape, Model& model, ParamGroups& groups, Adam& adam, NonFiniteFlag& flag,
                           const StepPlan& plan, const DeviceBatch& batch, const TrainingConfig& config,
                           uint64_t step, const std::function<void(Tape&, StepForward&)>& before_backward) {
  return run_step(
      tape, groups, adam, flag, plan, config, step,
      [&](Tape& t, StepForward& f) { pose_forward(t, model, plan, batch, config, f); }, before_backward);
}

}  // namespace momp
