// `joint`: every group trains every step on the soft blend with every loss term (the "- BCD"
// ablation of the paper's Table 2), with the blend weights (1 - eps) alpha + eps / K
// (docs/design.md, Training stages). Options: epsilon (default: the model's own).
#include <sstream>

#include "experiments/train/stage.hpp"

namespace momp {
namespace {

class JointStage : public Stage {
 public:
  JointStage(const ConfigNode& node, const StageContext& context) : run_(context.default_run) {
    if (node.defined()) {
      node.check_keys({"type", "epsilon"});
      run_.epsilon = (float)node.get_probability("epsilon", run_.epsilon);
    }
    run_.mode = MixtureMode::blend;
  }
  StepPlan plan(uint64_t) const override {
    StepPlan p;
    p.phase = "joint";
    p.run = run_;
    return p;
  }
  std::string describe() const override {
    std::ostringstream s;
    s << "joint (every group, soft blend, epsilon " << run_.epsilon << ")";
    return s.str();
  }

 private:
  MixtureRun run_;
};

MOMP_REGISTER(StageFactory, "joint", [](const ConfigNode& node, const StageContext& context) {
  return std::unique_ptr<Stage>(new JointStage(node, context));
});

}  // namespace
}  // namespace momp
