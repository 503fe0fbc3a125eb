// `em`: the "+ EM" ablation of the paper's Table 2 (docs/model.md, BCD training): the F/G cycle
// of bcd, but F steps train the translation network and every expert on the soft blend
// (weighted by the detached alpha) instead of one sampled expert per frame.
#include <sstream>

#include "experiments/train/stage.hpp"

namespace momp {
namespace {

class EmStage : public Stage {
 public:
  EmStage(const ConfigNode& node, const StageContext& context) : context_(context) {
    node.check_keys({"type", "f_per_g", "gating_group", "translation_terms", "gating_terms"});
    options_ = AlternatingOptions::from_yaml(node, context);
  }
  StepPlan plan(uint64_t step) const override {
    StepPlan p = alternating_plan(options_, context_, step);
    p.run.mode = MixtureMode::blend;
    return p;
  }
  std::string describe() const override {
    std::ostringstream s;
    s << "em (" << options_.f_per_g << " F : 1 G on the soft blend, gating group '" << options_.gating_group
      << "')";
    return s.str();
  }
  uint64_t cycle() const override { return options_.f_per_g + 1; }

 private:
  StageContext context_;
  AlternatingOptions options_;
};

MOMP_REGISTER(StageFactory, "em", [](const ConfigNode& node, const StageContext& context) {
  return std::unique_ptr<Stage>(new EmStage(node, context));
});

}  // namespace
}  // namespace momp
