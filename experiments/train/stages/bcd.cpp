// `bcd`: the paper's block coordinate descent (docs/model.md, BCD training). Cycles of f_per_g
// F steps (gating frozen; translation and one expert per frame, sampled from
// (1 - eps) alpha + eps / K over the unmasked experts) and one G step (only the gating network,
// soft blend, with the balance and variance terms). Epsilon falls linearly from eps_start to
// eps_end over the first eps_steps steps (default half of max_steps), then stays.
#include <algorithm>
#include <sstream>

#include "experiments/train/stage.hpp"

namespace momp {
namespace {

class BcdStage : public Stage {
 public:
  BcdStage(const ConfigNode& node, const StageContext& context) : context_(context) {
    node.check_keys({"type", "f_per_g", "gating_group", "translation_terms", "gating_terms", "eps_start",
                     "eps_end", "eps_steps"});
    options_ = AlternatingOptions::from_yaml(node, context);
    eps_start_ = node.get_probability("eps_start", eps_start_);
    eps_end_ = node.get_probability("eps_end", eps_end_);
    eps_steps_ = (uint64_t)node.get_integer("eps_steps", (long long)(context.max_steps / 2), 0, kMaxSteps);
  }

  /// eps_start at step 0, eps_end from step eps_steps on, linear in between.
  double epsilon(uint64_t step) const {
    if (eps_steps_ == 0 || step >= eps_steps_) return eps_end_;
    return eps_start_ + (eps_end_ - eps_start_) * ((double)step / (double)eps_steps_);
  }

  StepPlan plan(uint64_t step) const override {
    StepPlan p = alternating_plan(options_, context_, step);
    if (p.phase == "F") {
      p.run.mode = MixtureMode::sample;
      p.run.epsilon = (float)epsilon(step);
    }
    return p;
  }
  std::string describe() const override {
    std::ostringstream s;
    s << "bcd (" << options_.f_per_g << " F : 1 G, gating group '" << options_.gating_group << "', epsilon "
      << eps_start_ << " -> " << eps_end_ << " over " << eps_steps_ << " steps)";
    return s.str();
  }
  uint64_t cycle() const override { return options_.f_per_g + 1; }

 private:
  StageContext context_;
  AlternatingOptions options_;
  double eps_start_ = 0.5, eps_end_ = 0.0;
  uint64_t eps_steps_ = 0;
};

MOMP_REGISTER(StageFactory, "bcd", [](const ConfigNode& node, const StageContext& context) {
  return std::unique_ptr<Stage>(new BcdStage(node, context));
});

}  // namespace
}  // namespace momp
