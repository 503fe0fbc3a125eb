// Layer norm over the last dimension (kernels/layer_norm.cl): forward saving per-row mean and
// rstd, backward for x, gain and bias with deterministic fixed-order column reductions.
// Launchers check shapes (ShapeError), enqueue and never wait.
#pragma once
#include "core/tensor.hpp"

namespace momp {

constexpr float kLayerNormEps = 1e-6f;

/// y = (x - mean) * rstd * gain + bias over the last dimension C of x (biased variance,
/// rstd = 1 / sqrt(var + eps)); gain, bias [C]; mean, rstd [rows] are written for backward.
void layer_norm(const Tensor& x, const Tensor& gain, const Tensor& bias, float eps, const Tensor& y,
                const Tensor& mean, const Tensor& rstd);

/// The layer norm of each row of x [rows, C] (any leading shape) with gain and bias [G, C]:
/// row r uses gain[r % G], so x [N, G, C] normalises each group with its own affine (the
/// mixture's grouped networks, core/ag_moe.hpp) in one launch. `xhat`, when defined (the shape
/// of x), also gets (x - mean) * rstd. G = 1 gives layer_norm's bits.
void layer_norm_grouped(const Tensor& x, const Tensor& gain, const Tensor& bias, float eps, const Tensor& y,
                        const Tensor& mean, const Tensor& rstd, const Tensor& xhat = Tensor());

/// Gradient outputs of layer_norm_backward: each written as beta * old + new, skipped when
/// undefined (beta 0 never reads the old value).
struct LayerNormGrads {
  Tensor dx;
  float beta_x = 0;
  Tensor dgain;
  float beta_gain = 0;
  Tensor dbias;
  float beta_bias = 0;
};

/// From x, gain, the saved mean / rstd and dy = dL/dy.
void layer_norm_backward(const Tensor& x, const Tensor& gain, const Tensor& mean, const Tensor& rstd,
                         const Tensor& dy, const LayerNormGrads& grads);

/// Rows summed in order by one work-item of the column reductions (fixed: results do not
/// depend on the device). Exposed for the masked batch norm, which uses the same scheme.
constexpr size_t kColumnRowsPerPart = 32;

}  // namespace momp
