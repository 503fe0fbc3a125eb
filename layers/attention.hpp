// Multi-head attention as PT builds it (SPEC 2.2): separate q, k, v Linears with bias, the fused
// scaled-dot-product kernel (q scaled by 1/sqrt(d/h), masks, softmax, weight dropout), then the
// output Linear with bias. Self-attention passes the same input for query and key/value.
#pragma once
#include "core/attention.hpp"
#include "layers/linear.hpp"

namespace momp {

class MultiHeadAttention : public Layer {
 public:
  static constexpr const char* kSummary = "multi-head attention: q/k/v/out Linears around the fused kernel";
  struct Options {
    size_t dim = 0, heads = 1;
    float dropout = 0.0f;  ///< on the attention weights
    static Options from_yaml(const ConfigNode& node);
  };
  MultiHeadAttention(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "multi_head_attention"; }
  std::string describe() const override;
  /// query [B, Tq, d], key_value [B, Tk, d]; `masks` carries causal / lengths / query offset
  /// (its heads, scale and dropout are taken from this layer's options).
  Var forward(Tape& tape, const Var& query, const Var& key_value, AttentionOptions masks);

 private:
  Options options_;
  Linear *q_ = nullptr, *k_ = nullptr, *v_ = nullptr, *out_ = nullptr;
};

}  // namespace momp
