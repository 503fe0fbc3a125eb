#include "layers/motion_primitives.hpp"

#include <algorithm>

#include "core/ag_moe.hpp"
#include "core/ag_noise.hpp"
#include "core/ag_softmax.hpp"

namespace momp {

namespace {

// Restores the tape's recording flag on scope exit.
struct RecordingGuard {
  Tape& tape;
  bool saved;
  RecordingGuard(Tape& t, bool on) : tape(t), saved(t.recording()) { tape.set_recording(saved && on); }
  ~RecordingGuard() { tape.set_recording(saved); }
};

// Makes `op` the index of the tape's next RNG op (same seed and step). Tape has no setter for
// it: set_rng restarts the count at 0, then it counts up.
void seek_rng_op(Tape& tape, uint32_t op) {
  tape.set_rng(tape.rng_seed(), tape.rng_step());
  for (uint32_t i = 0; i < op; ++i) tape.next_rng_op();
}

// The index the tape's next RNG op will get, without taking it.
uint32_t peek_rng_op(Tape& tape) {
  const uint32_t op = tape.next_rng_op();
  seek_rng_op(tape, op);
  return op;
}

struct MixtureState : StepState {
  std::unique_ptr<StepState> experts, gating;
};

}  // namespace

MixtureMode parse_mixture_mode(const std::string& s) {
  if (s == "blend") return MixtureMode::blend;
  if (s == "sample") return MixtureMode::sample;
  if (s == "argmax") return MixtureMode::argmax;
  throw ConfigError("unknown mixture mode '" + s + "' (blend, sample, argmax)");
}

const char* mixture_mode_name(MixtureMode m) {
  switch (m) {
    case MixtureMode::blend:
      return "blend";
    case MixtureMode::sample:
      return "sample";
    case MixtureMode::argmax:
      return "argmax";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------

MotionPrimitives::Options MotionPrimitives::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "num_experts", "expert", "gating", "gating_group", "mode", "epsilon",
                   "masked_experts", "literal_eq9_eq10"});
  Options o;
  o.num_experts = node.get_size("num_experts", o.num_experts, 1, kMaxExperts);
  o.expert = node.child("expert");
  o.gating = node.child("gating");
  o.gating_group = node.get<std::string>("gating_group", o.gating_group);
  if (o.gating_group.empty()) node.fail("gating_group", "must name a parameter group");
  if (node.has("mode")) {
    std::string m = node.get<std::string>("mode", "blend");
    if (m != "blend" && m != "sample" && m != "argmax")
      node.fail("mode", "expected blend, sample or argmax, got '" + m + "'");
    o.mode = parse_mixture_mode(m);
  }
  o.epsilon = (float)node.get_probability("epsilon", o.epsilon);
  o.masked_experts = node.get<std::vector<int>>("masked_experts", {});
  for (int k : o.masked_experts)
    if (k < 0 || (size_t)k >= o.num_experts)
      node.fail("masked_experts",
                "expert " + std::to_string(k) + " is outside 0.." + std::to_string(o.num_experts - 1));
  std::vector<bool> hit(o.num_experts, false);
  for (int k : o.masked_experts) hit[(size_t)k] = true;
  if (std::find(hit.begin(), hit.end(), false) == hit.end())
    node.fail("masked_experts", "at least one expert must stay active");
  o.literal_eq9_eq10 = node.get<bool>("literal_eq9_eq10", o.literal_eq9_eq10);
  return o;
}

MotionPrimitives::MotionPrimitives(const Options& o, const Args& args, LayerBuild& build,
                                   const std::string& path)
    : PoseHead(path), options_(o), frame_size_(build.frame_size) {
  const size_t K = o.num_experts;
  experts_ = child(build_layer_as<MixtureNetwork>(o.expert, {K, args.input_size, frame_size_}, build,
                                                  sub("experts"), "causal_transformer"));
  LayerBuild gating_build = build.in_group(o.gating_group);
  gating_group_ = gating_build.group;
  gating_ = child(build_layer_as<MixtureNetwork>(o.gating, {1, args.input_size, K}, gating_build,
                                                 sub("gating"), "causal_transformer"));
}

std::string MotionPrimitives::describe() const {
  return std::to_string(options_.num_experts) + " experts -> " + std::to_string(frame_size_) + ", mode " +
         mixture_mode_name(options_.mode) + ", gating in group '" + gating_group_->name() + "'";
}

Tensor MotionPrimitives::mask(Device& device, const MixtureRun& run) const {
  const size_t K = options_.num_experts;
  if (run.masked_experts.empty()) return Tensor();
  if (run.masked_experts != mask_list_ || !mask_.defined()) {
    // Uploaded once per distinct list, so a decode loop does no host transfer per step.
    std::vector<int32_t> masked(K, 0);
    for (int k : run.masked_experts) {
      MOMP_REQUIRE(k >= 0 && (size_t)k < K, ConfigError,
                   path() << ": masked expert " << k << " is outside 0.." << K - 1);
      masked[(size_t)k] = 1;
    }
    size_t active = 0;
    for (int32_t m : masked) active += m == 0;
    MOMP_REQUIRE(active > 0, ConfigError, path() << ": masking every expert leaves nothing to blend");
    mask_ = Tensor::from_host_i32(device, {K}, masked);
    mask_list_ = run.masked_experts;
  }
  return mask_;
}

Var MotionPrimitives::gate(Tape& tape, const Var& logits, const MixtureRun& run) const {
  Tensor masked = mask(tape.device(), run);
  return softmax(tape, masked.defined() ? mask_logits(tape, logits, masked) : logits);
}

void MotionPrimitives::combine(Tape& tape, const Var& ye, const Var& alpha, const MixtureRun& run,
                               Outputs& out) const {
  out.set("alpha", alpha);
  out.set("experts", ye);
  const Tensor masked = mask(tape.device(), run);
  Tensor choice;
  switch (run.mode) {
    case MixtureMode::blend: {
      // eps = 0 blends alpha itself (no mixing op: the same bits as without epsilon).
      const Var w = run.epsilon > 0.0f ? mix_uniform(tape, alpha, run.epsilon, masked) : alpha;
      out.set("frames", moe_blend(tape, ye, w, frame_size_));
      return;
    }
    case MixtureMode::sample:
      choice = choose_expert(alpha.value(), masked, run.epsilon, false, next_rng_key(tape));
      break;
    case MixtureMode::argmax:
      choice = choose_expert(alpha.value(), masked, 0.0f, true, RngKey{});
      break;
  }
  out.set("choice", Var::constant(choice));
  out.set("frames", moe_select(tape, ye, choice, frame_size_));
}

void MotionPrimitives::forward(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run,
                               Outputs& out) {
  Var ye = experts_->forward(tape, r, lengths);
  // A frozen gating network, or a mode whose alpha gets no gradient: record nothing for it
  // (its ops then return constants, so alpha is detached and r gets nothing through it).
  const bool record = gating_group_->requires_grad() && run.mode == MixtureMode::blend;
  // L_B and L_V regularise the gating network alone (docs/model.md, Balance and variance
  // losses), but the GN reads r: when r records gradients (the translation network trains in
  // this step), they would reach the translation network through the GN. Then a second GN pass
  // on a constant view of r gives "alpha_regularised" for those losses, and the first pass (on
  // r) gives the blend's alpha. Two passes are exact: the GN gets both losses' gradients, r only
  // the regression's. Detaching the GN's input for everything would also drop the regression's
  // gradient into r through the GN, which the joint stage keeps (docs/design.md). With r a
  // constant (G steps) one pass already gives exactly that: no second pass.
  const bool split = record && tape.recording() && r.requires_grad();
  const uint32_t rng_op = split ? peek_rng_op(tape) : 0;
  Var alpha;
  {
    RecordingGuard guard(tape, record);
    alpha = gate(tape, gating_->forward(tape, r, lengths), run);
  }
  if (split) {
    // The same RNG op indices as the first pass: the same dropout masks, so the same alpha; the
    // counter ends where the first pass left it.
    seek_rng_op(tape, rng_op);
    Var second = gate(tape, gating_->forward(tape, Var::constant(r.value()), lengths), run);
    // A caller may backpropagate without the losses (frames only): then this pass gets zeros.
    out.set("alpha_regularised", optional_output(tape, second));
  }
  combine(tape, ye, alpha, run, out);
}

void MotionPrimitives::losses(Tape& tape, const Outputs& out, const LossTargets& targets, LossTerms& terms) {
  terms.emplace_back("regression",
                     reg_loss(tape, out.get("frames"), targets.frames, targets.regression, targets.lengths));
  // The second gating pass's alpha when forward() made one (r records gradients: see there).
  const Var& alpha = out.has("alpha_regularised") ? out.get("alpha_regularised") : out.get("alpha");
  Var both = alpha_losses(tape, alpha, targets.lengths, options_.literal_eq9_eq10);
  terms.emplace_back("balance", slice(tape, both, 0, 0, 1));
  terms.emplace_back("variance", slice(tape, both, 0, 1, 2));
}

std::unique_ptr<StepState> MotionPrimitives::start(Device& device, size_t batch, size_t max_len) {
  auto state = std::make_unique<MixtureState>();
  state->experts = experts_->start(device, batch, max_len);
  state->gating = gating_->start(device, batch, max_len);
  return state;
}

void MotionPrimitives::step(Tape& tape, const Var& r_new, StepState* state, const MixtureRun& run,
                            Outputs& out) {
  auto* s = dynamic_cast<MixtureState*>(state);
  MOMP_CHECK(s, path() << ": state built for another head");
  RecordingGuard guard(tape, false);
  Var ye = experts_->forward(tape, r_new, Tensor(), s->experts.get());
  Var alpha = gate(tape, gating_->forward(tape, r_new, Tensor(), s->gating.get()), run);
  combine(tape, ye, alpha, run, out);
}

MOMP_REGISTER_LAYER(PoseHead, "motion_primitives", MotionPrimitives);

}  // namespace momp
