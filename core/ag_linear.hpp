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

/// An attention layer's key and value tensors of one kind: weights, biases or caches.
struct KeyValue {
  Tensor k, v;
};

/// Zeroed key and value caches of `shape` each, allocated as one slab (v right after k), as
/// linear_into_caches and grouped_linear_into_caches need them.
KeyValue key_value_caches(Device& device, const Shape& shape);

/// Inference (no gradient): a decoding step's keys and values. x [B, T, in] through the key and
/// the value projections (w.k, w.v [out, in]; biases [out], or both undefined), written straight
/// into rows pos .. pos+T-1 of the caches [B, L, out]: one GEMM batched over the pair and the
/// sentences whose C rows are the caches' (no copy, one launch for both). Weights, biases and
/// caches must each be a pair in one buffer, the value after the key (core/gemm.hpp,
/// gemm_pair): a layer declares its parameters in that order and allocates its caches with
/// key_value_caches. Other rows are left as they are. A deferred pre-norm runs in the launch.
void linear_into_caches(const PreNormed& x, const KeyValue& w, const KeyValue& bias, const KeyValue& cache,
                        size_t pos);

/// For the backward of an op with a LinearEpilogue (this one and grouped_linear): the gradient
/// at the GEMM's output as [rows, cols] (out's gradient masked by out > 0 under the ReLU, where
/// y > 0 exactly where the pre-activation is), after adding it to the residual's gradient.
Tensor linear_epilogue_backward(const Var& out, const Var& residual, bool relu, size_t rows, size_t cols);

}  // namespace momp
