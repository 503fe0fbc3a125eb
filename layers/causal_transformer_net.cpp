#include "layers/causal_transformer_net.hpp"

#include <cmath>

#include "core/ag_activation.hpp"
#include "core/ag_attention.hpp"
#include "core/ag_moe.hpp"
#include "core/ag_noise.hpp"
#include "core/basic_ops.hpp"

namespace momp {

namespace {

/// Per-layer key/value caches of incremental decoding.
struct CausalNetState : StepState {
  std::vector<QueryKeyValue> slabs;  ///< one per layer
  size_t length = 0;                 ///< frames appended so far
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

// residual + dropout(x w_g^T + b_g). With dropout the identity (evaluation, or p = 0) the
// residual is the GEMM's epilogue: one launch instead of two.
Var residual_branch(Tape& tape, const Var& residual, const Var& x, const Var& w, const Var& b, float p) {
  if (skip_identity_dropout(tape, p)) return grouped_linear(tape, x, w, &b, false, {&residual});
  return add(tape, residual, dropout(tape, grouped_linear(tape, x, w, &b, false), p));
}

}  // namespace

CausalNetOptions CausalNetOptions::from_yaml(const ConfigNode& node) {
  node.check_keys({"type", "hidden_size", "num_layers", "num_heads", "ff_size", "dropout",
                   "positional_encoding", "max_len"});
  CausalNetOptions o;
  o.hidden_size = node.get_size("hidden_size", o.hidden_size);
  o.num_layers = node.get_size("num_layers", o.num_layers, 1, kMaxLayers);
  o.num_heads = node.get_size("num_heads", o.num_heads);
  o.ff_size = node.get_size("ff_size", o.ff_size);
  o.dropout = node.get_dropout("dropout", o.dropout);
  o.positional_encoding = node.get<bool>("positional_encoding", o.positional_encoding);
  o.max_len = node.get_size("max_len", o.max_len);
  if (o.hidden_size % o.num_heads != 0)
    node.fail("num_heads", "hidden_size " + std::to_string(o.hidden_size) +
                               " must be divisible by num_heads " + std::to_string(o.num_heads));
  return o;
}

GroupedEncoderLayer::GroupedEncoderLayer(size_t G, const CausalNetOptions& o, LayerBuild& build,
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

Var GroupedEncoderLayer::forward(Tape& tape, const Var& x, const Tensor& lengths, const QueryKeyValue* slab,
                                 size_t offset) {
  const float p = o_.dropout;
  // In a decoding step each pre-norm runs inside the GEMMs that read it (grouped_pre_norm).
  PreNormed xn = grouped_pre_norm(tape, x, ln1_g_->var, ln1_b_->var);
  AttentionOptions masks;
  masks.heads = groups_ * o_.num_heads;  // the groups are extra heads: [B, T, G * H * dh]
  masks.causal = true;
  masks.dropout = p;
  masks.key_lengths = lengths;
  Var a;
  if (slab) {
    // Append this call's rows at positions offset.., then attend over the cache. Decoding has
    // no backward, so the new queries, keys and values go straight into the slab: one GEMM
    // for all three at a step (the parameters were declared q, k, v, evenly spaced), no copy.
    const size_t T = x.shape()[1], max_len = slab->k.shape()[1];
    MOMP_REQUIRE(offset + T <= max_len, ShapeError,
                 path() << ": cache of " << max_len << " positions is full (" << offset + T << " needed)");
    const StepQueries q =
        grouped_linear_qkv_into_slab(xn, {wq_->var.value(), wk_->var.value(), wv_->var.value()},
                                     {bq_->var.value(), bk_->var.value(), bv_->var.value()}, *slab, offset);
    masks.query_offset = offset;
    masks.query_batch_stride = q.batch_stride;
    a = attention(tape, Var::constant(q.q), Var::constant(slab->k), Var::constant(slab->v), masks);
  } else {
    masks.query_lengths = lengths;
    Var q = grouped_linear(tape, xn, wq_->var, &bq_->var, false);
    a = attention(tape, q, grouped_linear(tape, xn, wk_->var, &bk_->var, false),
                  grouped_linear(tape, xn, wv_->var, &bv_->var, false), masks);
  }
  Var h = residual_branch(tape, x, a, wo_->var, bo_->var, p);
  PreNormed hn = grouped_pre_norm(tape, h, ln2_g_->var, ln2_b_->var);
  Var u = dropout(tape, grouped_linear(tape, hn, w1_->var, &b1_->var, false, {nullptr, true}), p);
  return residual_branch(tape, h, u, w2_->var, b2_->var, p);
}

GroupedCausalNet::GroupedCausalNet(const Options& o, const Args& args, LayerBuild& build,
                                   const std::string& path)
    : MixtureNetwork(path), groups_(args.groups), out_size_(args.output_size), o_(o) {
  const size_t G = args.groups, in_size = args.input_size, out_size = args.output_size, d = o.hidden_size;
  w_in_ = param(build, "input_layer.weight", {G, d, in_size}, Init::xavier_uniform_stacked);
  b_in_ = param(build, "input_layer.bias", {G, d}, Init::zeros);
  for (size_t i = 0; i < o.num_layers; ++i)
    layers_.push_back(
        child(std::make_unique<GroupedEncoderLayer>(G, o, build, sub("layers." + std::to_string(i)))));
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

std::unique_ptr<StepState> GroupedCausalNet::start(Device& device, size_t batch, size_t max_len) const {
  auto c = std::make_unique<CausalNetState>();
  for (size_t i = 0; i < layers_.size(); ++i) {
    // Zero-filled: positions not yet written are hidden by the causal mask, never NaN.
    // One slab per layer: a step writes its queries, keys and values in one launch.
    c->slabs.push_back(self_attention_slab(device, {batch, max_len, groups_ * o_.hidden_size}));
  }
  return c;
}

Var GroupedCausalNet::forward(Tape& tape, const Var& r, const Tensor& lengths, StepState* state) {
  MOMP_REQUIRE(r.value().rank() == 3, ShapeError,
               path() << ": input " << shape_str(r.shape()) << ", expected [B, T, d]");
  CausalNetState* cache = nullptr;
  if (state) {
    cache = dynamic_cast<CausalNetState*>(state);
    MOMP_CHECK(cache && cache->slabs.size() == layers_.size(), path() << ": state built for another network");
  }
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
    h = cache ? layers_[i]->forward(tape, h, lengths, &cache->slabs[i], offset)
              : layers_[i]->forward(tape, h, lengths);
  if (cache) cache->length += r.shape()[1];
  return grouped_linear(tape, grouped_pre_norm(tape, h, ln_g_->var, ln_b_->var), w_out_->var, &b_out_->var,
                        false);
}

MOMP_REGISTER_LAYER(MixtureNetwork, "causal_transformer", GroupedCausalNet);

}  // namespace momp
