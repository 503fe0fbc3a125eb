// The causal transformer mixture network (registered as mixture_network `causal_transformer`):
// G causal pre-norm transformer encoders side by side, each an input Linear on r, L layers of
// x + Attn(LN(x)) then x + FF(LN(x)), a final LN and an output Linear, all with per-group
// weights stacked over G ([G, out, in]) and run in the same launches: activations are
// [B, T, G * d] and attention runs with G * heads heads. MOMP's experts (G = K, out = F) and
// its gating network (G = 1, out = K) are this network (docs/model.md, Motion primitives
// (experts) and Gating network; docs/moe.md).
#pragma once
#include "core/ag_linear.hpp"
#include <vector>

#include "layers/roles.hpp"

namespace momp {

/// The sizes of one grouped causal encoder.
struct CausalNetOptions {
  size_t hidden_size = 128, num_layers = 2, num_heads = 2, ff_size = 512;
  float dropout = 0.0f;
  bool positional_encoding = false;  ///< r already carries position (docs/model.md)
  size_t max_len = 2048;
  static CausalNetOptions from_yaml(const ConfigNode& node);
};

/// One encoder layer with G groups: x + Attn(LN(x)), then x + FF(LN(x)), per-group weights.
class GroupedEncoderLayer : public Layer {
 public:
  GroupedEncoderLayer(size_t groups, const CausalNetOptions& o, LayerBuild& build, const std::string& path);
  std::string type() const override { return "grouped_encoder_layer"; }
  /// The default's projection and feed-forward rows, plus G groups of [B, heads, T, T] score
  /// and probability matrices and their gradients.
  double activation_floats(double batch, double length) const override {
    return Layer::activation_floats(batch, length) +
           4.0 * (double)groups_ * batch * (double)o_.num_heads * length * length;
  }
  /// x [B, T, G * d]. With a decoding slab (self_attention_slab, [B, max_len, G * d] parts) the
  /// T rows are positions offset.. of the sequence: their queries, keys and values are written
  /// into the slab and attention reads it (causal, query offset).
  Var forward(Tape& tape, const Var& x, const Tensor& lengths, const QueryKeyValue* slab = nullptr,
              size_t offset = 0);

 private:
  size_t groups_;
  CausalNetOptions o_;
  Param *ln1_g_, *ln1_b_, *wq_, *bq_, *wk_, *bk_, *wv_, *bv_, *wo_, *bo_;
  Param *ln2_g_, *ln2_b_, *w1_, *b1_, *w2_, *b2_;
};

class GroupedCausalNet : public MixtureNetwork {
 public:
  static constexpr const char* kSummary =
      "G causal transformer encoders on r, stacked weights, one set of launches";
  using Options = CausalNetOptions;
  GroupedCausalNet(const Options& options, const Args& args, LayerBuild& build, const std::string& path);
  std::string type() const override { return "causal_transformer"; }
  std::string describe() const override;

  /// r [B, T, in] -> [B, T, G * out]. With a state, r holds the next frames (appended).
  Var forward(Tape& tape, const Var& r, const Tensor& lengths, StepState* state = nullptr) override;
  std::unique_ptr<StepState> start(Device& device, size_t batch, size_t max_len) const override;

 private:
  size_t groups_, out_size_;
  CausalNetOptions o_;
  Param *w_in_, *b_in_, *ln_g_, *ln_b_, *w_out_, *b_out_;
  std::vector<GroupedEncoderLayer*> layers_;
  Tensor pe_;  ///< [max_len, G * d] tiled sinusoid table (positional_encoding only)
};

}  // namespace momp
