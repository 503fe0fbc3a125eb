// Differentiable ops of the mixture of motion primitives (layers/motion_primitives.hpp,
// docs/moe.md). G groups (experts) run in the same launches: activations are [..., G * C]
// with group g's features at [g * C, (g + 1) * C), so attention over them is attention with
// G * H heads, and group parameters are stacked: weight [G, out, in], bias / gain [G, C].
// Expert outputs are [..., K * F], alpha [..., K]. Kernels: kernels/moe.cl and the GEMM.
#pragma once
#include <vector>

#include "core/ag_linear.hpp"
#include "core/autograd.hpp"
#include "core/layer_norm.hpp"
#include "core/noise.hpp"

namespace momp {

/// Per-group Linear: y[..., g, :] = x_g w[g]^T + b[g], w [G, out, in], b [G, out] (or null).
/// shared_input: x is [..., in] and every group reads it (A stride 0: one plain GEMM over the
/// stacked [G * out, in] weight); otherwise x is [..., G * in]. y is [..., G * out].
/// With `epilogue` (core/ag_linear.hpp), y = relu(residual + x_g w[g]^T + b[g]) in the same
/// GEMM launch (residual [..., G * out]).
/// A deferred pre-norm (grouped_pre_norm, one norm per group) runs in the GEMM's launch and
/// never records.
Var grouped_linear(Tape& tape, const PreNormed& x, const Var& w, const Var* bias, bool shared_input,
                   const LinearEpilogue& epilogue = {});

/// Inference (no gradient): linear_qkv_into_slab grouped. The q, k and v grouped_linear of x
/// [B, T, G * in] (weights [G, out, in], biases [G, out]) written straight into rows pos ..
/// pos+T-1 of the slab's three [B, L, G * out] parts, no copy. At T = 1 (a decoding step) one
/// GEMM batched over groups and the three projections; at T > 1 one per projection (groups,
/// sentences and projections would be three batch levels). Weights, biases and slab are evenly
/// spaced in one buffer each, as linear_qkv_into_slab requires. A deferred grouped pre-norm runs
/// in the launches.
StepQueries grouped_linear_qkv_into_slab(const PreNormed& x, const QueryKeyValue& w,
                                         const QueryKeyValue& bias, const QueryKeyValue& slab, size_t pos);

/// Layer norm of each group's C features (x [..., G * C]), then the group's own gain and bias
/// (gain, bias [G, C]): the normalisation without affine (core/layer_norm.hpp with unit gain)
/// followed by a grouped affine op, both in one closure.
Var grouped_layer_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps = kLayerNormEps);

/// grouped_layer_norm(x) as a PreNormed (core/ag_layer_norm.hpp): deferred to the grouped
/// products when defer_pre_norm, else computed.
PreNormed grouped_pre_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias,
                           float eps = kLayerNormEps);

/// y[r, :] = sum_k alpha[r, k] ye[r, k, :]: ye [..., K * F], alpha [..., K], y [..., F].
/// Backward: dye_k = alpha_k dy, dalpha_k = <ye_k, dy>.
Var moe_blend(Tape& tape, const Var& ye, const Var& alpha, size_t frame_size);

/// y[r, :] = ye[r, choice[r], :] (hard selection; choice int32 [rows]). Backward:
/// dye_k = M_k dy with M the one-hot of choice; no gradient to anything else.
Var moe_select(Tape& tape, const Var& ye, const Tensor& choice, size_t frame_size);

/// Per-frame expert: a draw from (1 - eps) alpha + eps / K_active over the unmasked experts with
/// element r of the Philox stream `key` (argmax false), or the first largest alpha among them
/// (argmax true). alpha [..., K]; masked: int32 [K] (masked[k] != 0: expert k is never
/// chosen, whatever eps and its alpha) or undefined (none masked; then K_active = K). Returns
/// int32 with alpha's shape minus the last dimension. Not differentiable.
Tensor choose_expert(const Tensor& alpha, const Tensor& masked, float eps, bool argmax, const RngKey& key);

/// The blend weights with a uniform share: alpha' = (1 - eps) alpha + eps / K_active on the
/// unmasked experts and exactly 0 on the masked ones (masked as for choose_expert). alpha [..., K].
/// Backward: dalpha = (1 - eps) dalpha' on the unmasked experts, 0 on the masked ones.
Var mix_uniform(Tape& tape, const Var& alpha, float eps, const Tensor& masked);

/// y = x for an output that a loss may leave unread (the mixture's "alpha_regularised"): backward
/// passes dy to x, or zeros when no loss wrote dy, so the closures recorded before it still find
/// a gradient to read. y shares x's values.
Var optional_output(Tape& tape, const Var& x);

/// logits with the experts whose masked[k] != 0 set to -1e30 (softmax gives them exactly 0).
/// masked: int32 [K]. Gradient: dy where not masked, 0 where masked.
Var mask_logits(Tape& tape, const Var& logits, const Tensor& masked);

/// Balance and variance losses on alpha [B, T, K] over the valid frames t < lengths[b]
/// (docs/model.md, Balance and variance losses). The default forms:
/// L_B = (1/K) sum_k (mean_u alpha_u^k - 1/K)^2, L_V = -(1/N) sum_u var_k(alpha_u^k) (population
/// variance). literal: eq. 9 and 10 as printed, L_B = sum_u (1/K) sum_k (alpha_u^k - 1/K)^2,
/// L_V = -sum_u var_k(alpha_u^k), which cancel exactly. Returns [2] = (L_B, L_V).
Var alpha_losses(Tape& tape, const Var& alpha, const Tensor& lengths, bool literal = false);

}  // namespace momp
