#include "layers/linear_pose_head.hpp"

#include "core/ag_linear.hpp"

namespace momp {

LinearPoseHead::Options LinearPoseHead::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type"});
  return {};
}

LinearPoseHead::LinearPoseHead(const Options&, const Args& args, LayerBuild& build, const std::string& path)
    : PoseHead(path), in_(args.input_size), out_(build.frame_size) {
  weight_ = param(build, "weight", {out_, in_}, Init::xavier_uniform);
}

std::string LinearPoseHead::describe() const {
  return std::to_string(in_) + " -> " + std::to_string(out_) + ", no bias";
}

void LinearPoseHead::forward(Tape& tape, const Var& r, const Tensor&, const MixtureRun&, Outputs& out) {
  out.set("frames", linear(tape, r, weight_->var, nullptr));
}

void LinearPoseHead::losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) {
  terms.emplace_back("regression",
                     reg_loss(tape, out.get("frames"), targets.frames, targets.regression, targets.lengths));
}

MOMP_REGISTER_LAYER(PoseHead, "linear", LinearPoseHead);

}  // namespace momp
