// Fused multi-head scaled-dot-product attention (kernels/attention.cl, docs/attention.md).
// q [B, Tq, H*dh], k and v [B, Tk, H*dh], out [B, Tq, H*dh]: heads interleaved in the last
// dimension, exactly as a Linear's output holds them, so no transposes. Masks are causal,
// key lengths and query lengths (int32 [B] tensors); dropout acts on the attention weights.
// Forward is one launch; backward is two (dq + delta per query row, then dk/dv per key quad).
// Every function checks shapes (ShapeError naming them), enqueues and returns without waiting.
#pragma once
#include <cstdint>

#include "core/tensor.hpp"

namespace momp {

struct AttentionOptions {
  size_t heads = 1;
  bool causal = false;      ///< query t sees keys 0 .. query_offset + t
  size_t query_offset = 0;  ///< position of query row 0 among the keys (KV-cache decoding)
  float scale = 0.0f;       ///< 0: 1/sqrt(dh), as PT's q / sqrt(d/h)
  float dropout = 0.0f;     ///< p on the attention weights (active only when training)
  Tensor key_lengths;       ///< int32 [B]: keys >= length are hidden; undefined: none
  Tensor query_lengths;     ///< int32 [B]: rows >= length give 0, get 0 gradient; undefined: none
  /// Forward only: elements from one sentence's query rows to the next's in q's buffer; 0: Tq *
  /// H*dh (q contiguous). With a stride q is a view of the first sentence's rows (its shape
  /// the logical [B, Tq, H*dh]) and the buffer must reach the last sentence's: a decoding step's
  /// queries, written into a slab by the same GEMM as its keys and values (core/ag_linear.hpp).
  size_t query_batch_stride = 0;
};

/// The Philox key of one attention call's dropout: (seed, step, op) as Tape hands them out.
/// p == 0 (the default) means no dropout.
struct AttentionDropout {
  float p = 0.0f;
  uint64_t seed = 0, step = 0;
  uint32_t op = 0;
};

/// The scale actually used: opt.scale, or 1/sqrt(dh) when it is 0.
float attention_scale(const AttentionOptions& opt, size_t head_dim);

/// out = softmax(scale q k^T + masks) (with dropout) v per batch and head. lse [B, H, Tq]
/// receives each row's logsumexp for the backward; pass an undefined Tensor to skip it
/// (inference). Reads q, k, v, the length tensors; writes out (every element) and lse.
void attention_forward(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionOptions& opt,
                       const AttentionDropout& drop, const Tensor& out, const Tensor& lse);

/// Gradients of the forward above, given its out and lse and dL/dout. Each of dq, dk, dv may
/// be undefined (not wanted); a defined one gets g = beta * g + gradient, every element
/// written (beta 0 never reads it). Two launches (one when dk and dv are both undefined).
void attention_backward(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& out,
                        const Tensor& lse, const Tensor& dout, const AttentionOptions& opt,
                        const AttentionDropout& drop, const Tensor& dq, float beta_q, const Tensor& dk,
                        float beta_k, const Tensor& dv, float beta_v);

}  // namespace momp
