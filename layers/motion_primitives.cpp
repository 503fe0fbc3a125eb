#include "layers/motion_primitives.hpp"

#include <algorithm>
#include <cmath>

#include "core/ag_activation.hpp"
#include "core/ag_attention.hpp"
#include "core/ag_moe.hpp"
#include "core/ag_noise.hpp"
#include "core/ag_softmax.hpp"
#include "core/basic_ops.hpp"

namespace momp {

namespace {

// Restores the tape's recording flag on scope exit.
struct RecordingGuard {
  Tape& tape;
  bool saved;
  RecordingGuard(Tape& t, bool on) : tape(t), saved(t.recording()) { tape.set_recording(saved && on); }
  ~RecordingGuard() { tape.set_recording(saved); }
};

// x [B, T, C] + table[offset : offset + T] (a constant, so dx = dy).
Var add_positions(Tape& tape, const Var& x, const Tensor& table, size_t offset) {
  const size_t b = x.shape()[0], t = x.shape()[1], c = x.shape()[2];
  MOMP_REQUIRE(offset + t <= table.shape()[0], ShapeError,
               "motion_primitives: positions up to " << offset + t << " exceed max_len " << table.shape()[0]);
  Tensor y = Tensor::empty(tape.device(), x.shape());
  bias_add(x.value().view({b, t * c}), table.slice(offset, offset + t).view({t * c}), y.view({b, t * c}));
  return make_identity_grad_output(tape, y, x);
}

}  // namespace

MixtureNetOptions MixtureNetOptions::from_yaml(const ConfigNode& node) {
  node.check_keys({"hidden_size", "num_layers", "num_heads", "ff_size", "dropout",
                   "positional_encoding", "max_len"});
  MixtureNetOptions o;
  o.hidden_size = node.get<unsigned long>("hidden_size", o.hidden_size);
  o.num_layers = node.get<unsigned long>("num_layers", o.num_layers);
  o.num_heads = node.get<unsigned long>("num_heads", o.num_heads);
  o.ff_size = node.get<unsigned long>("ff_size", o.ff_size);
  o.dropout = node.get<float>("dropout", o.dropout);
  o.positional_encoding = node.get<bool>("positional_encoding", o.positional_encoding);
  o.max_len = node.get<unsigned long>("max_len", o.max_len);
  if (o.hidden_size == 0) node.fail("hidden_size", "must be at least 1");
  if (o.num_layers == 0) node.fail("num_layers", "must be at least 1");
  if (o.ff_size == 0) node.fail("ff_size", "must be at least 1");
  if (o.num_heads == 0 || o.hidden_size % o.num_heads != 0)
    node.fail("num_heads", "hidden_size " + std::to_string(o.hidden_size) +
                               " must be divisible by num_heads " + std::to_string(o.num_heads));
  if (o.dropout < 0.0f || o.dropout >= 1.0f) node.fail("dropout", "must be in [0, 1)");
  if (o.max_len == 0) node.fail("max_len", "must be at least 1");
  return o;
}

MixtureMode parse_mixture_mode(const std::string& s) {
  if (s == "blend") return MixtureMode::blend;
  if (s == "sample") return MixtureMode::sample;
  if (s == "argmax") return MixtureMode::argmax;
  throw ConfigError("unknown mixture mode '" + s + "' (blend, sample, argmax)");
}

const char* mixture_mode_name(MixtureMode m) {
  switch (m) {
    case MixtureMode::blend: return "blend";
    case MixtureMode::sample: return "sample";
    case MixtureMode::argmax: return "argmax";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------

GroupedEncoderLayer::GroupedEncoderLayer(size_t G, const MixtureNetOptions& o, LayerBuild& build,
                                         const std::string& path)
    : Layer(path), groups_(G), o_(o) {
  const size_t d = o.hidden_size, f = o.ff_size;
  ln1_g_ = param(build, "layer_norm.weight", {G, d}, Init::ones);
  ln1_b_ = param(build, "layer_norm.bias", {G, d}, Init::zeros);
  wq_ = param(build, "self_attn.q_layer.weight", {G, d, d}, Init::xavier_uniform_stacked);
  bq_ = param(build, "self_attn.q_layer.bias", {G, d}, Init::zeros);
  wk_ = param(build, "self_attn.k_layer.weight", {G, d, d}, Init::xavier_uniform_stacked);
  bk_ = param(build, "self_attn.k_layer.bias", {G, d}, Init::zeros);
  wv_ = param(build, "self_attn.v_layer.weight", {G, d, d}, Init::xavier_uniform_stacked);
  bv_ = param(build, "self_attn.v_layer.bias", {G, d}, Init::zeros);
  wo_ = param(build, "self_attn.output_layer.weight", {G, d, d}, Init::xavier_uniform_stacked);
  bo_ = param(build, "self_attn.output_layer.bias", {G, d}, Init::zeros);
  ln2_g_ = param(build, "feed_forward.layer_norm.weight", {G, d}, Init::ones);
  ln2_b_ = param(build, "feed_forward.layer_norm.bias", {G, d}, Init::zeros);
  w1_ = param(build, "feed_forward.linear_in.weight", {G, f, d}, Init::xavier_uniform_stacked);
  b1_ = param(build, "feed_forward.linear_in.bias", {G, f}, Init::zeros);
  w2_ = param(build, "feed_forward.linear_out.weight", {G, d, f}, Init::xavier_uniform_stacked);
  b2_ = param(build, "feed_forward.linear_out.bias", {G, d}, Init::zeros);
}

Var GroupedEncoderLayer::forward(Tape& tape, const Var& x, const Tensor& lengths, const Tensor* k_cache,
                                 const Tensor* v_cache, size_t offset) {
  const float p = o_.dropout;
  Var xn = grouped_layer_norm(tape, x, ln1_g_->var, ln1_b_->var);
  Var q = grouped_linear(tape, xn, wq_->var, &bq_->var, false);
  Var k = grouped_linear(tape, xn, wk_->var, &bk_->var, false);
  Var v = grouped_linear(tape, xn, wv_->var, &bv_->var, false);
  AttentionOptions masks;
  masks.heads = groups_ * o_.num_heads;  // the groups are extra heads: [B, T, G * H * dh]
  masks.causal = true;
  masks.dropout = p;
  masks.key_lengths = lengths;
  Var a;
  if (k_cache) {
    // Append this call's keys and values at positions offset.., then attend over the cache.
    const size_t B = x.shape()[0], T = x.shape()[1], C = x.shape()[2];
    const size_t max_len = k_cache->shape()[1];
    MOMP_REQUIRE(offset + T <= max_len, ShapeError,
                 path() << ": cache of " << max_len << " positions is full (" << offset + T << " needed)");
    for (int which = 0; which < 2; ++which) {
      const Tensor& cache = which ? *v_cache : *k_cache;
      const Tensor& src = which ? v.value() : k.value();
      Tensor dst(cache.storage(), cache.offset() + offset * C, {cache.numel() - offset * C}, DType::f32);
      copy_block(src, T * C, dst, max_len * C, B, T * C);
    }
    masks.query_offset = offset;
    a = attention(tape, q, Var::constant(*k_cache), Var::constant(*v_cache), masks);
  } else {
    masks.query_lengths = lengths;
    a = attention(tape, q, k, v, masks);
  }
  Var h = add(tape, x, dropout(tape, grouped_linear(tape, a, wo_->var, &bo_->var, false), p));
  Var hn = grouped_layer_norm(tape, h, ln2_g_->var, ln2_b_->var);
  Var u = dropout(tape, relu(tape, grouped_linear(tape, hn, w1_->var, &b1_->var, false)), p);
  return add(tape, h, dropout(tape, grouped_linear(tape, u, w2_->var, &b2_->var, false), p));
}

GroupedCausalNet::GroupedCausalNet(size_t G, size_t in_size, size_t out_size, const MixtureNetOptions& o,
                                   LayerBuild& build, const std::string& path)
    : Layer(path), groups_(G), out_size_(out_size), o_(o) {
  const size_t d = o.hidden_size;
  w_in_ = param(build, "input_layer.weight", {G, d, in_size}, Init::xavier_uniform_stacked);
  b_in_ = param(build, "input_layer.bias", {G, d}, Init::zeros);
  for (size_t i = 0; i < o.num_layers; ++i)
    layers_.push_back(child(std::make_unique<GroupedEncoderLayer>(G, o, build, sub("layers." + std::to_string(i)))));
  ln_g_ = param(build, "layer_norm.weight", {G, d}, Init::ones);
  ln_b_ = param(build, "layer_norm.bias", {G, d}, Init::zeros);
  w_out_ = param(build, "output_layer.weight", {G, out_size, d}, Init::xavier_uniform_stacked);
  b_out_ = param(build, "output_layer.bias", {G, out_size}, Init::zeros);
}

std::string GroupedCausalNet::describe() const {
  return std::to_string(groups_) + " x (" + std::to_string(o_.num_layers) + " causal layers, d " +
         std::to_string(o_.hidden_size) + ", " + std::to_string(o_.num_heads) + " heads, ff " +
         std::to_string(o_.ff_size) + " -> " + std::to_string(out_size_) + ")";
}

GroupedCausalNet::Cache GroupedCausalNet::start_cache(Device& device, size_t batch, size_t max_len) const {
  Cache c;
  for (size_t i = 0; i < layers_.size(); ++i) {
    // Zero-filled: positions not yet written are hidden by the causal mask, never NaN.
    c.k.push_back(Tensor::zeros(device, {batch, max_len, groups_ * o_.hidden_size}));
    c.v.push_back(Tensor::zeros(device, {batch, max_len, groups_ * o_.hidden_size}));
  }
  return c;
}

Var GroupedCausalNet::forward(Tape& tape, const Var& r, const Tensor& lengths, Cache* cache) {
  MOMP_REQUIRE(r.value().rank() == 3, ShapeError,
               path() << ": input " << shape_str(r.shape()) << ", expected [B, T, d]");
  const size_t offset = cache ? cache->length : 0;
  Var h = grouped_linear(tape, r, w_in_->var, &b_in_->var, true);
  if (o_.positional_encoding) {
    if (!pe_.defined()) {
      const size_t d = o_.hidden_size, C = groups_ * d;
      std::vector<float> pe(o_.max_len * C);  // PT's table, the same for every group
      for (size_t p = 0; p < o_.max_len; ++p)
        for (size_t i = 0; i < d; ++i) {
          const size_t even = i & ~size_t(1);
          double w = std::exp(-(double)even * std::log(10000.0) / (double)d);
          float v = (float)((i & 1) ? std::cos((double)p * w) : std::sin((double)p * w));
          for (size_t g = 0; g < groups_; ++g) pe[p * C + g * d + i] = v;
        }
      pe_ = Tensor::from_host(tape.device(), {o_.max_len, C}, pe);
    }
    h = add_positions(tape, h, pe_, offset);
  }
  for (size_t i = 0; i < layers_.size(); ++i)
    h = cache ? layers_[i]->forward(tape, h, lengths, &cache->k[i], &cache->v[i], offset)
              : layers_[i]->forward(tape, h, lengths);
  if (cache) cache->length += r.shape()[1];
  h = grouped_layer_norm(tape, h, ln_g_->var, ln_b_->var);
  return grouped_linear(tape, h, w_out_->var, &b_out_->var, false);
}

// ---------------------------------------------------------------------------------------------

MotionPrimitives::Options MotionPrimitives::Options::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "num_experts", "input_size", "expert", "gating", "mode", "epsilon",
                   "masked_experts", "literal_eq9_eq10", "lambda_balance", "lambda_variance"});
  Options o;
  o.num_experts = node.get<unsigned long>("num_experts", o.num_experts);
  o.input_size = node.get<unsigned long>("input_size", o.input_size);
  if (o.num_experts == 0) node.fail("num_experts", "must be at least 1");
  if (o.input_size == 0) node.fail("input_size", "must be at least 1");
  if (node.has("expert")) o.expert = MixtureNetOptions::from_yaml(node.section("expert"));
  if (node.has("gating")) o.gating = MixtureNetOptions::from_yaml(node.section("gating"));
  if (node.has("mode")) {
    std::string m = node.get<std::string>("mode", "blend");
    if (m != "blend" && m != "sample" && m != "argmax") node.fail("mode", "expected blend, sample or argmax, got '" + m + "'");
    o.mode = parse_mixture_mode(m);
  }
  o.epsilon = node.get<float>("epsilon", o.epsilon);
  if (o.epsilon < 0.0f || o.epsilon > 1.0f) node.fail("epsilon", "must be in [0, 1]");
  o.masked_experts = node.get<std::vector<int>>("masked_experts", {});
  for (int k : o.masked_experts)
    if (k < 0 || (size_t)k >= o.num_experts)
      node.fail("masked_experts", "expert " + std::to_string(k) + " is outside 0.." + std::to_string(o.num_experts - 1));
  std::vector<bool> hit(o.num_experts, false);
  for (int k : o.masked_experts) hit[(size_t)k] = true;
  if (std::find(hit.begin(), hit.end(), false) == hit.end())
    node.fail("masked_experts", "at least one expert must stay active");
  o.literal_eq9_eq10 = node.get<bool>("literal_eq9_eq10", o.literal_eq9_eq10);
  o.lambda_balance = node.get<float>("lambda_balance", o.lambda_balance);
  o.lambda_variance = node.get<float>("lambda_variance", o.lambda_variance);
  return o;
}

MotionPrimitives::MotionPrimitives(const Options& o, LayerBuild& build, const std::string& path,
                                   ParamGroup* gating_group)
    : SequenceLayer(path), options_(o), frame_size_(build.frame_size),
      gating_group_(gating_group ? gating_group : build.group) {
  experts_ = child(std::make_unique<GroupedCausalNet>(o.num_experts, o.input_size, frame_size_, o.expert,
                                                      build, sub("experts")));
  LayerBuild gating_build = build;
  gating_build.group = gating_group_;
  gating_ = child(std::make_unique<GroupedCausalNet>(1, o.input_size, o.num_experts, o.gating,
                                                     gating_build, sub("gating")));
}

std::string MotionPrimitives::describe() const {
  return std::to_string(options_.num_experts) + " experts -> " + std::to_string(frame_size_) +
         ", mode " + mixture_mode_name(options_.mode) +
         (gating_group_ ? ", gating in group '" + gating_group_->name() + "'" : std::string());
}

Var MotionPrimitives::gate(Tape& tape, const Var& logits, const MixtureRun& run) const {
  const size_t K = options_.num_experts;
  if (run.masked_experts.empty()) return softmax(tape, logits);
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
    mask_ = Tensor::from_host_i32(tape.device(), {K}, masked);
    mask_list_ = run.masked_experts;
  }
  return softmax(tape, mask_logits(tape, logits, mask_));
}

MixtureOutput MotionPrimitives::combine(Tape& tape, const Var& ye, const Var& alpha, const MixtureRun& run) const {
  MixtureOutput out;
  out.alpha = alpha;
  out.experts = ye;
  switch (run.mode) {
    case MixtureMode::blend: out.y = moe_blend(tape, ye, alpha, frame_size_); break;
    case MixtureMode::sample:
      out.choice = choose_expert(alpha.value(), run.epsilon, false, next_rng_key(tape));
      out.y = moe_select(tape, ye, out.choice, frame_size_);
      break;
    case MixtureMode::argmax:
      out.choice = choose_expert(alpha.value(), 0.0f, true, RngKey{});
      out.y = moe_select(tape, ye, out.choice, frame_size_);
      break;
  }
  return out;
}

MixtureOutput MotionPrimitives::run(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run) {
  Var ye = experts_->forward(tape, r, lengths);
  // A frozen gating network, or a mode whose alpha gets no gradient: record nothing for it
  // (its ops then return constants, so alpha is detached and r gets nothing through it).
  const bool record = gating_group_->requires_grad() && run.mode == MixtureMode::blend;
  Var alpha;
  {
    RecordingGuard guard(tape, record);
    alpha = gate(tape, gating_->forward(tape, r, lengths), run);
  }
  return combine(tape, ye, alpha, run);
}

Var MotionPrimitives::forward(Tape& tape, const Var& r, const SeqContext& ctx) {
  return run(tape, r, ctx.lengths, default_run()).y;
}

MotionPrimitives::GateLosses MotionPrimitives::gate_losses(Tape& tape, const Var& alpha, const Tensor& lengths) const {
  GateLosses g;
  g.both = alpha_losses(tape, alpha, lengths, options_.literal_eq9_eq10);
  g.weighted = add(tape, scale(tape, slice(tape, g.both, 0, 0, 1), options_.lambda_balance),
                   scale(tape, slice(tape, g.both, 0, 1, 2), options_.lambda_variance));
  return g;
}

MotionPrimitives::Cache MotionPrimitives::start_cache(Device& device, size_t batch, size_t max_len) const {
  return {experts_->start_cache(device, batch, max_len), gating_->start_cache(device, batch, max_len)};
}

MixtureOutput MotionPrimitives::step(Tape& tape, const Var& r, Cache& cache, const MixtureRun& run,
                                     const Tensor& lengths) {
  RecordingGuard guard(tape, false);
  Var ye = experts_->forward(tape, r, lengths, &cache.experts);
  Var alpha = gate(tape, gating_->forward(tape, r, lengths, &cache.gating), run);
  return combine(tape, ye, alpha, run);
}

MOMP_REGISTER_LAYER("motion_primitives", MotionPrimitives);

}  // namespace momp
