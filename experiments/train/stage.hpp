// Training stages (docs/training.md, Stages; docs/design.md, Training stages): a stage plans
// each step — which parameter groups train, the mixture's mode and epsilon, which loss terms
// apply — and the trainer carries the plan out. A plan is a function of the step number only,
// so a resumed run replans exactly. Each stage is one file under stages/, registered by name:
//   MOMP_REGISTER(momp::StageFactory, "bcd", make_bcd_stage);
// and chosen in YAML (`training.stage.type`); a new stage needs no trainer change.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/registry.hpp"
#include "layers/roles.hpp"

namespace momp {

/// What one step does.
struct StepPlan {
  std::string phase;                    ///< "joint", "F" or "G" (logs, throughput)
  std::set<std::string> frozen_groups;  ///< no gradients recorded, no optimizer step
  MixtureRun run;                       ///< the mixture's mode, epsilon, masked experts
  std::set<std::string> skipped_terms;  ///< loss terms left out of this step's objective
};

class Stage {
 public:
  virtual ~Stage() = default;
  /// The plan of step `step` (0-based).
  virtual StepPlan plan(uint64_t step) const = 0;
  /// One line for the log: the type and its options.
  virtual std::string describe() const = 0;
  /// Steps per cycle (BCD: f_per_g + 1), over which throughput is averaged.
  virtual uint64_t cycle() const { return 1; }
};

/// Largest step count a config may give (max_steps, eps_steps): 10^12.
inline constexpr long long kMaxSteps = 1000000000000LL;

/// What a stage may read when it is built.
struct StageContext {
  uint64_t max_steps = 0;
  MixtureRun default_run;           ///< the model's own run (mode, epsilon, masked experts)
  std::vector<std::string> groups;  ///< the model's parameter groups by name
};

using StageFactory =
    std::function<std::unique_ptr<Stage>(const ConfigNode& node, const StageContext& context)>;

/// Builds the stage `node` names (`type`, default joint); ConfigError naming the key and the
/// registered stages when the type is unknown.
std::unique_ptr<Stage> build_stage(const ConfigNode& node, const StageContext& context);

// ---- shared by the alternating stages (bcd, em) ----

/// The F/G cycle: f_per_g F steps, then one G step, from step 0.
struct AlternatingOptions {
  uint64_t f_per_g = 3;
  std::string gating_group = "gating";
  /// Terms only the translation side learns from (left out of G steps), and terms that only
  /// regularise the gating network (left out of F steps): docs/model.md, BCD training.
  std::vector<std::string> translation_terms = {"ctc"}, gating_terms = {"balance", "variance"};
  /// Reads f_per_g, gating_group, translation_terms, gating_terms; the gating group must exist.
  static AlternatingOptions from_yaml(const ConfigNode& node, const StageContext& context);
};
bool is_g_step(const AlternatingOptions& o, uint64_t step);
/// The plan of an F or G step of the cycle; the caller sets the F step's mode and epsilon.
StepPlan alternating_plan(const AlternatingOptions& o, const StageContext& context, uint64_t step);

}  // namespace momp
