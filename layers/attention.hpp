// Multi-head attention as PT builds it (docs/model.md, Progressive Transformer architecture):
// separate q, k, v Linears with bias, the fused scaled-dot-product kernel (q scaled by 1/sqrt(d/h),
// masks, softmax, weight dropout), then the output Linear with bias. Self-attention passes the same
// input for query and key/value.
#pragma once
#include "core/attention.hpp"
#include "core/ag_linear.hpp"
#include "layers/linear.hpp"

namespace momp {

/// Projected keys and values for cached (incremental) decoding, each [B, Tk, d] with heads
/// interleaved as a Linear's output holds them (docs/decoding.md). A self-attention cache is a
/// decoding slab (self_attention_slab: q holds the queries' rows), so a step writes its queries,
/// keys and values in one launch; a cross-attention's has only k and v.
using KVCache = QueryKeyValue;

class MultiHeadAttention : public Layer {
 public:
  struct Options {
    size_t dim = 0, heads = 1;
    float dropout = 0.0f;  ///< on the attention weights
    static Options from_yaml(const ConfigNode& node);
  };
  MultiHeadAttention(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "multi_head_attention"; }
  std::string describe() const override;
  /// The score and probability matrices [B, heads, T, T] and their gradients (the projections
  /// are child Linears, counted there).
  double activation_floats(double batch, double length) const override {
    return 4.0 * batch * (double)options_.heads * length * length;
  }
  /// query [B, Tq, d], key_value [B, Tk, d]; `masks` carries causal / lengths / query offset
  /// (its heads, scale and dropout are taken from this layer's options).
  Var forward(Tape& tape, const Var& query, const Var& key_value, AttentionOptions masks);

  // Cached decoding (inference only: the tape must not record, since no gradient reaches a cache).
  /// A self-attention cache of max_len positions: [B, max_len, d] query rows, keys and values,
  /// zeroed, in one slab.
  KVCache empty_cache(Device& device, size_t batch, size_t max_len) const;
  /// Keys and values of key_value [B, S, d], computed once (cross-attention over the memory).
  KVCache project(Tape& tape, const Var& key_value);
  /// Causal self-attention of x_new [B, Tn, d] at positions pos .. pos+Tn-1: writes their keys
  /// and values into rows pos.. of `cache` (the projections' GEMMs write there), then attends
  /// over rows 0 .. pos+Tn-1. Equals rows pos.. of forward(prefix, prefix, causal). With
  /// `residual` [B, Tn, d], returns residual + that (in the output Linear's epilogue).
  /// x_new may be a deferred pre-norm (core/ag_layer_norm.hpp): q, k and v each normalise it in
  /// their GEMM's launch.
  Var forward_cached(Tape& tape, const PreNormed& x_new, const KVCache& cache, size_t pos,
                     const Var* residual = nullptr);
  /// query [B, Tq, d] over precomputed keys/values (cross-attention); masks as forward();
  /// `residual` as forward_cached.
  Var forward_over(Tape& tape, const PreNormed& query, const KVCache& cache, AttentionOptions masks,
                   const Var* residual = nullptr);

 private:
  /// The fused kernel and output Linear for already-projected queries over a cache.
  Var attend(Tape& tape, const Var& q, const KVCache& cache, AttentionOptions masks, const Var* residual);
  Options options_;
  Linear *q_ = nullptr, *k_ = nullptr, *v_ = nullptr, *out_ = nullptr;
};

}  // namespace momp
