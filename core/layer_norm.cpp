#include "core/layer_norm.hpp"

namespace momp {

namespace {

constexpr size_t kLocal = 64;
constexpr long kVW = 8;  // kernels/vec.h

Kernel ln_kernel(Device& d, const char* name) {
  return d.kernel("layer_norm", name, KernelOptions().def("VW", kVW));
}

struct Rows {
  size_t rows = 0, cols = 0;
};

Rows check_common(const char* op, const Tensor& x, const Tensor& gain, const Tensor& mean,
                  const Tensor& rstd) {
  MOMP_REQUIRE(x.rank() >= 1 && x.shape().back() > 0, ShapeError,
               op << ": x has shape " << shape_str(x.shape()) << ", expected rank >= 1 with C > 0");
  Rows r{x.numel() / x.shape().back(), x.shape().back()};
  check_shape(op, "gain", gain, {r.cols});
  check_shape(op, "mean", mean, {r.rows});
  check_shape(op, "rstd", rstd, {r.rows});
  return r;
}

}  // namespace

void layer_norm(const Tensor& x, const Tensor& gain, const Tensor& bias, float eps, const Tensor& y,
                const Tensor& mean, const Tensor& rstd) {
  Rows r = check_common("layer_norm", x, gain, mean, rstd);
  check_shape("layer_norm", "bias", bias, {r.cols});
  check_shape("layer_norm", "y", y, x.shape());
  MOMP_REQUIRE(eps >= 0, ShapeError, "layer_norm: eps " << eps << " is negative");
  if (r.rows == 0) return;
  ln_kernel(x.device(), "layer_norm_forward")
      .launch(r.rows, kLocal, (unsigned)r.rows, (unsigned)r.cols, 1u, eps, x, gain, bias, y, mean, rstd, 0u,
              y);
}

void layer_norm_grouped(const Tensor& x, const Tensor& gain, const Tensor& bias, float eps, const Tensor& y,
                        const Tensor& mean, const Tensor& rstd, const Tensor& xhat) {
  MOMP_REQUIRE(gain.rank() == 2 && gain.shape()[0] > 0 && gain.shape()[1] > 0, ShapeError,
               "layer_norm_grouped: gain has shape " << shape_str(gain.shape()) << ", expected [G, C]");
  const size_t G = gain.shape()[0], C = gain.shape()[1];
  check_shape("layer_norm_grouped", "bias", bias, {G, C});
  MOMP_REQUIRE(x.rank() >= 1 && x.shape().back() == C && (x.numel() / C) % G == 0, ShapeError,
               "layer_norm_grouped: x has shape " << shape_str(x.shape()) << ", expected [..., C = " << C
                                                  << "] with a multiple of " << G << " rows");
  const size_t rows = x.numel() / C;
  check_shape("layer_norm_grouped", "y", y, x.shape());
  check_shape("layer_norm_grouped", "mean", mean, {rows});
  check_shape("layer_norm_grouped", "rstd", rstd, {rows});
  if (xhat.defined()) check_shape("layer_norm_grouped", "xhat", xhat, x.shape());
  MOMP_REQUIRE(eps >= 0, ShapeError, "layer_norm_grouped: eps " << eps << " is negative");
  if (rows == 0) return;
  ln_kernel(x.device(), "layer_norm_forward")
      .launch(rows, kLocal, (unsigned)rows, (unsigned)C, (unsigned)G, eps, x, gain, bias, y, mean, rstd,
              xhat.defined() ? 1u : 0u, xhat.defined() ? xhat : y);
}

void layer_norm_backward(const Tensor& x, const Tensor& gain, const Tensor& mean, const Tensor& rstd,
                         const Tensor& dy, const LayerNormGrads& grads) {
  Rows r = check_common("layer_norm_backward", x, gain, mean, rstd);
  check_shape("layer_norm_backward", "dy", dy, x.shape());
  if (grads.dx.defined()) check_shape("layer_norm_backward", "dx", grads.dx, x.shape());
  if (grads.dgain.defined()) check_shape("layer_norm_backward", "dgain", grads.dgain, {r.cols});
  if (grads.dbias.defined()) check_shape("layer_norm_backward", "dbias", grads.dbias, {r.cols});
  Device& d = x.device();
  if (r.rows == 0) return;
  if (grads.dx.defined())
    ln_kernel(d, "layer_norm_backward_dx")
        .launch(r.rows, kLocal, (unsigned)r.rows, (unsigned)r.cols, x, gain, mean, rstd, dy, grads.beta_x,
                grads.dx);
  if (!grads.dgain.defined() && !grads.dbias.defined()) return;
  const size_t parts = (r.rows + kColumnRowsPerPart - 1) / kColumnRowsPerPart;
  Tensor pg = Tensor::empty(d, {parts, r.cols}), pb = Tensor::empty(d, {parts, r.cols});
  ln_kernel(d, "layer_norm_backward_partials")
      .launch(Range((r.cols + kVW - 1) / kVW, parts), Range(8, 8), (unsigned)r.rows, (unsigned)r.cols,
              (unsigned)kColumnRowsPerPart, (unsigned)parts, x, mean, rstd, dy, pg, pb);
  const Tensor& og = grads.dgain.defined() ? grads.dgain : pg;  // placeholders are never written
  const Tensor& ob = grads.dbias.defined() ? grads.dbias : pb;
  ln_kernel(d, "column_parts_sum")
      .launch(r.cols, kLocal, (unsigned)r.cols, (unsigned)parts, pg, grads.dgain.defined() ? 1 : 0,
              grads.beta_gain, og, pb, grads.dbias.defined() ? 1 : 0, grads.beta_bias, ob);
}

}  // namespace momp
