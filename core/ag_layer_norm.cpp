#include "core/ag_layer_norm.hpp"

namespace momp {

Var layer_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps) {
  Device& d = tape.device();
  const size_t cols = x.shape().empty() ? 0 : x.shape().back();
  const size_t rows = cols ? x.value().numel() / cols : 0;
  Tensor y = Tensor::empty(d, x.shape());
  Tensor mean = Tensor::empty(d, {rows}), rstd = Tensor::empty(d, {rows});
  layer_norm(x.value(), gain.value(), bias.value(), eps, y, mean, rstd);
  Var out = make_output(tape, y, {&x, &gain, &bias});
  if (out.requires_grad())
    tape.record([x, gain, bias, out, mean, rstd] {
      LayerNormGrads g;
      if (x.requires_grad()) g.dx = x.grad_target(g.beta_x);
      if (gain.requires_grad()) g.dgain = gain.grad_target(g.beta_gain);
      if (bias.requires_grad()) g.dbias = bias.grad_target(g.beta_bias);
      layer_norm_backward(x.value(), gain.value(), mean, rstd, out.grad(), g);
    });
  return out;
}

bool defer_pre_norm(const Tape& tape, size_t rows, size_t cols) {
  // A decoding step's rows (its batch), where the fused products were measured
  // (docs/benchmarks.md, Decoding: the layer norms at batch 32); a larger forward, an
  // evaluation's, keeps the separate norm and the products tuned for its rows.
  constexpr size_t kMaxRows = 64;
  if (tape.recording() || rows == 0 || rows > kMaxRows) return false;
  GemmSpec linear;  // the products that read a pre-norm: Linears, x W^T
  linear.m = rows, linear.n = 1, linear.k = cols, linear.trans_b = true;
  return gemm_fuses_layer_norm(linear, tape.device().info());
}

PreNormed pre_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps) {
  const size_t cols = x.shape().empty() ? 0 : x.shape().back();
  const size_t rows = cols ? x.value().numel() / cols : 0;
  if (!defer_pre_norm(tape, rows, cols)) return layer_norm(tape, x, gain, bias, eps);
  check_shape("pre_norm", "gain", gain.value(), {cols});
  check_shape("pre_norm", "bias", bias.value(), {cols});
  MOMP_REQUIRE(eps >= 0, ShapeError, "pre_norm: eps " << eps << " is negative");
  return PreNormed(x, GemmLayerNorm{gain.value(), bias.value(), 0, 0, eps});
}

}  // namespace momp
