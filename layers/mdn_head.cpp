#include "layers/mdn_head.hpp"

#include <cmath>

#include "core/ag_linear.hpp"
#include "core/basic_ops.hpp"
#include "core/mdn.hpp"

namespace momp {

MdnPoseHead::Options MdnPoseHead::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "num_components", "var_floor"});
  Options o;
  o.num_components = node.get_size("num_components", o.num_components, 1, kMaxExperts);
  o.var_floor = (float)node.get_weight("var_floor", o.var_floor);
  return o;
}

MdnPoseHead::MdnPoseHead(const Options& o, const Args& args, LayerBuild& build, const std::string& path)
    : PoseHead(path), options_(o), in_(args.input_size), joints_(build.frame_size - 1) {
  MOMP_CHECK(build.frame_size >= 2, path << ": frames need joints and a counter");
  const size_t N = o.num_components, NJ = N * joints_;
  w_logits_ = param(build, "logits.weight", {N, in_}, Init::xavier_uniform);
  b_logits_ = param(build, "logits.bias", {N}, Init::zeros);
  w_mean_ = param(build, "mean.weight", {NJ, in_}, Init::xavier_uniform);
  b_mean_ = param(build, "mean.bias", {NJ}, Init::zeros);
  w_var_ = param(build, "log_var.weight", {NJ, in_}, Init::xavier_uniform);
  b_var_ = param(build, "log_var.bias", {NJ}, Init::zeros);
  w_counter_ = param(build, "counter.weight", {1, in_}, Init::xavier_uniform);
  b_counter_ = param(build, "counter.bias", {1}, Init::zeros);
}

std::string MdnPoseHead::describe() const {
  return std::to_string(in_) + " -> " + std::to_string(options_.num_components) + " components x " +
         std::to_string(joints_) + " joints + counter, var floor " + std::to_string(options_.var_floor);
}

void MdnPoseHead::forward(Tape& tape, const Var& r, const Tensor&, const MixtureRun&, Outputs& out) {
  Var logits = linear(tape, r, w_logits_->var, &b_logits_->var);
  Var mean = linear(tape, r, w_mean_->var, &b_mean_->var);
  Var log_var = linear(tape, r, w_var_->var, &b_var_->var);
  Var counter = linear(tape, r, w_counter_->var, &b_counter_->var);
  // The mode component's mean carries no gradient: training reads the NLL, not these frames.
  Var joints = Var::constant(mdn_mode_mean(logits.value(), mean.value()));
  out.set("mdn_logits", logits);
  out.set("mdn_mean", mean);
  out.set("mdn_log_var", log_var);
  out.set("counter", counter);
  out.set("frames", concat(tape, {joints, counter}, 2));
}

void MdnPoseHead::losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) {
  const Tensor& y = targets.frames;
  const size_t B = y.dim(0), T = y.dim(1);
  Tensor joints = Tensor::empty(y.device(), {B, T, joints_});
  Tensor counter = Tensor::empty(y.device(), {B, T, 1});
  slice(y, 2, 0, joints_, joints);
  slice(y, 2, joints_, joints_ + 1, counter);
  MdnOptions mo;
  mo.var_floor = options_.var_floor;
  terms.emplace_back("mdn_nll", mdn_nll(tape, out.get("mdn_logits"), out.get("mdn_mean"),
                                        out.get("mdn_log_var"), joints, targets.lengths, mo));
  terms.emplace_back("regression",
                     reg_loss(tape, out.get("counter"), counter, targets.regression, targets.lengths));
}

MOMP_REGISTER_LAYER(PoseHead, "mdn", MdnPoseHead);

}  // namespace momp
