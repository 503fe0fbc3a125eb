// Differentiable layer norm over the last dimension (core/layer_norm.hpp): gradients for x,
// gain and bias, each only when that input needs one.
#pragma once
#include <optional>

#include "core/autograd.hpp"
#include "core/gemm.hpp"
#include "core/layer_norm.hpp"

namespace momp {

/// (x - mean) / sqrt(var + eps) * gain + bias over the last dimension; gain, bias [C].
Var layer_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps = kLayerNormEps);

/// A pre-norm sublayer's input: x's rows layer-normalised over the last dimension. Either `x`
/// holds the normalised rows, or `norm` is set, x holds the raw rows, and every product that
/// reads them (linear, linear_qkv_into_slab, grouped_linear, grouped_linear_qkv_into_slab) normalises
/// them inside its own GEMM launch (core/gemm.hpp, GemmLayerNorm): the same bits, one launch
/// fewer per sublayer of a decoding step. A Var converts to the first form.
struct PreNormed {
  PreNormed(const Var& normalised) : x(normalised) {}  // NOLINT(google-explicit-constructor)
  PreNormed(const Var& raw, const GemmLayerNorm& fused) : x(raw), norm(fused) {}
  Var x;
  std::optional<GemmLayerNorm> norm;
  /// The deferred norm's groups: its gain is [C] (1) or [groups, C] over x [..., groups * C].
  size_t groups() const { return norm && norm->gain.rank() == 2 ? norm->gain.dim(0) : 1; }
};

/// Whether a pre-norm of `rows` rows of `cols` may be left to the products: nothing records
/// (decoding, evaluation) and the products can fuse it (core/gemm.hpp, gemm_fuses_layer_norm).
bool defer_pre_norm(const Tape& tape, size_t rows, size_t cols);

/// layer_norm(x) as a PreNormed: deferred to the products when defer_pre_norm, else computed.
PreNormed pre_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps = kLayerNormEps);

}  // namespace momp
