// The Linear op on Vars (PyTorch layout): y = x w^T + b with x [..., in], w [out, in], b [out],
// and optionally a residual and a ReLU in the same GEMM launch.
// Forward and backward run on the GEMM of core/gemm.hpp; the bias gradient is its
// deterministic column reduction, so the whole op has fixed-order sums (same bits every run).
#pragma once
#include "core/ag_layer_norm.hpp"
#include "core/autograd.hpp"

namespace momp {

/// The GEMM's epilogue for a Linear (core/gemm.hpp, GemmSpec): y = relu(residual + x w^T + b)
/// in the same launch, the residual [..., out] and the ReLU each optional. A residual branch's
/// output layer or a feed-forward's first layer then needs no separate add or relu launch.
struct LinearEpilogue {
  const Var* residual = nullptr;
  bool relu = false;
};

/// y [..., out] = x w^T (+ bias), with `epilogue`. Backward (for whichever inputs need a
/// gradient), with dz = dy (times y > 0 under the ReLU): dx = dz w, dw += dz^T x, db += column
/// sums of dz (over every leading index), dresidual += dz. A deferred pre-norm (PreNormed,
/// core/ag_layer_norm.hpp) runs in the GEMM's launch; it never records.
Var linear(Tape& tape, const PreNormed& x, const Var& w, const Var* bias = nullptr,
           const LinearEpilogue& epilogue = {});

/// One attention layer's query, key and value tensors of one kind: its projections' weights or
/// biases, or its decoding slab. Over a memory (cross-attention) only k and v are set.
struct QueryKeyValue {
  Tensor q, k, v;
};

/// A self-attention's decoding slab: the queries' rows, the key cache and the value cache, each
/// of `shape` [B, L, out] and zeroed, in one buffer in that order, so that one GEMM writes a
/// step's queries, keys and values (linear_qkv_into_slab, grouped_linear_qkv_into_slab).
QueryKeyValue self_attention_slab(Device& device, const Shape& shape);

/// A decoding step's queries as attention reads them: `q` [B, T, out] a view of sentence 0's
/// new rows in the slab, `batch_stride` the elements to the next sentence's
/// (AttentionOptions::query_batch_stride).
struct StepQueries {
  Tensor q;
  size_t batch_stride = 0;
};

/// Inference (no gradient): a decoding step's q, k and v projections of x [B, T, in] (weights
/// [out, in]; biases [out], or all undefined) written straight into rows pos .. pos+T-1 of the
/// slab's three [B, L, out] parts: one GEMM batched over the three projections and the
/// sentences, whose C rows are the slab's (no copy). The weights, the biases and the slab must
/// each be evenly spaced in one buffer (core/gemm.hpp, gemm_stack): a layer declares q, k and v
/// in that order and allocates its slab with self_attention_slab. Other rows are left as they
/// are. A deferred pre-norm runs in the launch.
StepQueries linear_qkv_into_slab(const PreNormed& x, const QueryKeyValue& w, const QueryKeyValue& bias,
                                 const QueryKeyValue& slab, size_t pos);

/// For the backward of an op with a LinearEpilogue (this one and grouped_linear): the gradient
/// at the GEMM's output as [rows, cols] (out's gradient masked by out > 0 under the ReLU, where
/// y > 0 exactly where the pre-activation is), after adding it to the residual's gradient.
Tensor linear_epilogue_backward(const Var& out, const Var& residual, bool relu, size_t rows, size_t cols);

}  // namespace momp
