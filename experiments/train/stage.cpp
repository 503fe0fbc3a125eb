#include "experiments/train/stage.hpp"

#include <algorithm>

namespace momp {

std::unique_ptr<Stage> build_stage(const ConfigNode& node, const StageContext& context) {
  const std::string type = node.defined() ? node.require<std::string>("type") : "joint";
  const auto& registry = Registry<StageFactory>::instance();
  if (!registry.contains(type))
    node.fail("type", "unknown stage '" + type + "'; valid stages: " + registry.joined_names());
  return registry.get(type, "stage")(node, context);
}

AlternatingOptions AlternatingOptions::from_yaml(const ConfigNode& node, const StageContext& context) {
  AlternatingOptions o;
  o.f_per_g = node.get_size("f_per_g", o.f_per_g, 1, 1000);
  o.gating_group = node.get<std::string>("gating_group", o.gating_group);
  if (std::find(context.groups.begin(), context.groups.end(), o.gating_group) == context.groups.end()) {
    std::string names;
    for (const auto& g : context.groups) names += (names.empty() ? "" : ", ") + g;
    node.fail("gating_group", "the model has no parameter group '" + o.gating_group +
                                  "' to alternate with (its groups: " + names +
                                  "); alternating stages need a mixture pose head");
  }
  o.translation_terms = node.get<std::vector<std::string>>("translation_terms", o.translation_terms);
  o.gating_terms = node.get<std::vector<std::string>>("gating_terms", o.gating_terms);
  return o;
}

bool is_g_step(const AlternatingOptions& o, uint64_t step) { return step % (o.f_per_g + 1) == o.f_per_g; }

StepPlan alternating_plan(const AlternatingOptions& o, const StageContext& context, uint64_t step) {
  StepPlan p;
  p.run = context.default_run;
  if (is_g_step(o, step)) {
    // G: only the gating network learns, on the soft blend, with its regularisers.
    p.phase = "G";
    for (const auto& g : context.groups)
      if (g != o.gating_group) p.frozen_groups.insert(g);
    p.run.mode = MixtureMode::blend;
    p.run.epsilon = 0.0f;
    p.skipped_terms.insert(o.translation_terms.begin(), o.translation_terms.end());
  } else {
    p.phase = "F";
    p.frozen_groups.insert(o.gating_group);
    p.skipped_terms.insert(o.gating_terms.begin(), o.gating_terms.end());
  }
  return p;
}

}  // namespace momp
