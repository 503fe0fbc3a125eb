// MOMP's mixture of motion primitives (SPEC 5.4-5.7, docs/moe.md): K experts and a gating
// network, each an input Linear on r, a causal pre-norm transformer encoder over r_{0..t} and
// an output Linear (experts: to the frame; gating: to K logits, softmax per frame -> alpha).
// The K experts run batched in the same launches: parameters are stacked over K
// (weight [K, out, in]), activations are [B, T, K * d] and attention runs with K * heads heads.
// Modes: blend (soft), sample (one expert per frame from (1 - eps) alpha + eps / K, Philox-keyed,
// gradient only to the chosen expert), argmax; experts can be masked (logit -> -1e30).
// Groups: experts go to the LayerBuild's group, the gating network to a second ParamGroup
// (constructor argument; the registry's builder puts both in the build's group).
#pragma once
#include <vector>

#include "layers/sequence_layer.hpp"

namespace momp {

/// The sizes of one grouped causal encoder (experts or gating network).
struct MixtureNetOptions {
  size_t hidden_size = 128, num_layers = 2, num_heads = 2, ff_size = 512;
  float dropout = 0.0f;
  bool positional_encoding = false;  ///< r already carries position (SPEC 5.4)
  size_t max_len = 2048;
  static MixtureNetOptions from_yaml(const ConfigNode& node);
};

enum class MixtureMode { blend, sample, argmax };
MixtureMode parse_mixture_mode(const std::string& s);
const char* mixture_mode_name(MixtureMode m);

/// Per-call choices (training stages and decoding set them).
struct MixtureRun {
  MixtureMode mode = MixtureMode::blend;
  float epsilon = 0.0f;             ///< sample mode: uniform-expert share
  std::vector<int> masked_experts;  ///< experts whose logit is -1e30 before the softmax
};

struct MixtureOutput {
  Var y;          ///< [B, T, F]: the blended or selected frame
  Var alpha;      ///< [B, T, K]: blending coefficients (detached in sample mode / frozen GN)
  Var experts;    ///< [B, T, K * F]: expert k's frame at [k F, (k + 1) F)
  Tensor choice;  ///< int32 [B, T]: chosen expert (sample and argmax modes), else undefined
};

/// One encoder layer with G groups: x + Attn(LN(x)), then x + FF(LN(x)), per-group weights.
class GroupedEncoderLayer : public Layer {
 public:
  GroupedEncoderLayer(size_t groups, const MixtureNetOptions& o, LayerBuild& build, const std::string& path);
  std::string type() const override { return "grouped_encoder_layer"; }
  /// x [B, T, G * d]. With k_cache / v_cache ([B, max_len, G * d], zero-filled) the T rows are
  /// positions offset.. of the sequence: their keys and values are written into the caches and
  /// attention reads the caches (causal, query offset).
  Var forward(Tape& tape, const Var& x, const Tensor& lengths, const Tensor* k_cache = nullptr,
              const Tensor* v_cache = nullptr, size_t offset = 0);

 private:
  size_t groups_;
  MixtureNetOptions o_;
  Param *ln1_g_, *ln1_b_, *wq_, *bq_, *wk_, *bk_, *wv_, *bv_, *wo_, *bo_;
  Param *ln2_g_, *ln2_b_, *w1_, *b1_, *w2_, *b2_;
};

/// G causal encoders side by side: shared input Linear, the layers, a final LN and an output
/// Linear, all with per-group weights.
class GroupedCausalNet : public Layer {
 public:
  GroupedCausalNet(size_t groups, size_t in_size, size_t out_size, const MixtureNetOptions& o,
                   LayerBuild& build, const std::string& path);
  std::string type() const override { return "grouped_causal_net"; }
  std::string describe() const override;

  /// Per-layer key/value caches for incremental decoding.
  struct Cache {
    std::vector<Tensor> k, v;
    size_t length = 0;  ///< frames appended so far
  };
  Cache start_cache(Device& device, size_t batch, size_t max_len) const;
  /// r [B, T, in] -> [B, T, G * out]. With a cache, r holds the next frames (appended).
  Var forward(Tape& tape, const Var& r, const Tensor& lengths, Cache* cache = nullptr);
  size_t groups() const { return groups_; }

 private:
  size_t groups_, out_size_;
  MixtureNetOptions o_;
  Param *w_in_, *b_in_, *ln_g_, *ln_b_, *w_out_, *b_out_;
  std::vector<GroupedEncoderLayer*> layers_;
  Tensor pe_;  ///< [max_len, G * d] tiled sinusoid table (positional_encoding only)
};

class MotionPrimitives : public SequenceLayer {
 public:
  static constexpr const char* kSummary = "mixture of K causal motion-primitive experts and a gating network";
  struct Options {
    size_t num_experts = 8;
    size_t input_size = 256;  ///< d of r
    MixtureNetOptions expert, gating;
    MixtureMode mode = MixtureMode::blend;  ///< default for forward()
    float epsilon = 0.0f;
    std::vector<int> masked_experts;
    bool literal_eq9_eq10 = false;
    float lambda_balance = 1.0f, lambda_variance = 1.0f;
    static Options from_yaml(const ConfigNode& node);
  };
  /// Experts' parameters go to build.group, the gating network's to gating_group (or
  /// build.group when null).
  MotionPrimitives(const Options& options, LayerBuild& build, const std::string& path,
                   ParamGroup* gating_group = nullptr);
  std::string type() const override { return "motion_primitives"; }
  std::string describe() const override;

  /// r [B, T, input_size], ctx.lengths int32 [B]: the mixture in the options' mode -> [B, T, F].
  Var forward(Tape& tape, const Var& r, const SeqContext& ctx) override;
  /// The mixture in run's mode with alpha, the expert frames and the choice. The gating network
  /// runs without recording when its parameters are frozen or the mode is not blend (alpha
  /// gets no gradient there), so a frozen gating network records nothing. Sample mode takes
  /// one RNG op index from the tape.
  MixtureOutput run(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run);
  MixtureRun default_run() const { return {options_.mode, options_.epsilon, options_.masked_experts}; }

  /// L_B and L_V on alpha over valid frames (SPEC 5.6; literal_eq9_eq10 picks eq. 9/10 as
  /// printed): [2] = (L_B, L_V), and lambda_B L_B + lambda_V L_V as a one-element Var.
  struct GateLosses {
    Var both, weighted;
  };
  GateLosses gate_losses(Tape& tape, const Var& alpha, const Tensor& lengths) const;

  /// Incremental decoding: caches for both networks; step() appends frames r [B, T', d]
  /// (usually T' = 1) and returns the mixture of those positions (no gradient).
  struct Cache {
    GroupedCausalNet::Cache experts, gating;
  };
  Cache start_cache(Device& device, size_t batch, size_t max_len) const;
  MixtureOutput step(Tape& tape, const Var& r, Cache& cache, const MixtureRun& run,
                     const Tensor& lengths = Tensor());

  const Options& options() const { return options_; }
  size_t frame_size() const { return frame_size_; }
  GroupedCausalNet& experts() { return *experts_; }
  GroupedCausalNet& gating() { return *gating_; }

 private:
  Var gate(Tape& tape, const Var& logits, const MixtureRun& run) const;  ///< mask + softmax
  MixtureOutput combine(Tape& tape, const Var& ye, const Var& alpha, const MixtureRun& run) const;
  Options options_;
  size_t frame_size_;
  ParamGroup* gating_group_;
  GroupedCausalNet* experts_ = nullptr;
  GroupedCausalNet* gating_ = nullptr;
  mutable std::vector<int> mask_list_;  ///< the masked list mask_ was built for
  mutable Tensor mask_;                 ///< int32 [K] on the device
};

}  // namespace momp
