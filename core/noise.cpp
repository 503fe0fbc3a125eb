#include "core/noise.hpp"

namespace momp {

namespace {

constexpr size_t kLocal = 64;

constexpr size_t kPerItem = 32;  // elements per work-item: 8 Philox blocks (kernels/noise.cl)

// Work-items for t, with the RNG index range checked.
size_t items(const char* op, const Tensor& t, size_t per_item = kPerItem) {
  MOMP_REQUIRE(t.numel() < (size_t(1) << 32) - kPerItem, ShapeError,
               op << ": " << t.numel() << " elements; the RNG index is 32-bit");
  return (t.numel() + per_item - 1) / per_item;
}

void same(const char* op, const Tensor& a, const char* what, const Tensor& b) {
  if (a.shape() != b.shape())
    throw ShapeError(std::string(op) + ": " + what + " has shape " + shape_str(b.shape()) + ", expected " +
                     shape_str(a.shape()));
}

float keep_scale(const char* op, float p) {
  MOMP_REQUIRE(p >= 0.0f && p <= 1.0f, ShapeError, op << ": p = " << p << " is outside [0, 1]");
  return p < 1.0f ? 1.0f / (1.0f - p) : 0.0f;
}

}  // namespace

void random_bits(const RngKey& key, const Tensor& out, bool one_block_path) {
  MOMP_REQUIRE(out.dtype() == DType::i32, ShapeError, "random_bits: out must be int32");
  size_t nb = items("random_bits", out, one_block_path ? 4 : kPerItem);
  if (nb == 0) return;
  out.device()
      .kernel("noise", one_block_path ? "random_bits_scalar" : "random_bits")
      .launch(nb, kLocal, (unsigned)out.numel(), key.seed, key.step, (unsigned)key.op, out);
}

void dropout(const Tensor& x, float p, const RngKey& key, const Tensor& y) {
  same("dropout", x, "y", y);
  float scale = keep_scale("dropout", p);
  size_t nb = items("dropout", x);
  if (nb == 0) return;
  x.device()
      .kernel("noise", "dropout_forward")
      .launch(nb, kLocal, (unsigned)x.numel(), key.seed, key.step, (unsigned)key.op, p, scale, x, y);
}

void dropout_backward(const Tensor& dy, float p, const RngKey& key, float beta, const Tensor& dx) {
  same("dropout_backward", dy, "dx", dx);
  float scale = keep_scale("dropout_backward", p);
  size_t nb = items("dropout_backward", dy);
  if (nb == 0) return;
  dy.device()
      .kernel("noise", "dropout_backward")
      .launch(nb, kLocal, (unsigned)dy.numel(), key.seed, key.step, (unsigned)key.op, p, scale, dy, beta, dx);
}

void add_feature_noise(const Tensor& x, const Tensor& stds, float rate, bool zero_last_feature,
                       const RngKey& key, const Tensor& y) {
  MOMP_REQUIRE(x.rank() >= 1 && x.shape().back() > 0, ShapeError,
               "add_feature_noise: x has shape " << shape_str(x.shape()));
  check_shape("add_feature_noise", "stds", stds, {x.shape().back()});
  same("add_feature_noise", x, "y", y);
  size_t nb = items("add_feature_noise", x);
  if (nb == 0) return;
  x.device()
      .kernel("noise", "feature_noise")
      .launch(nb, kLocal, (unsigned)x.numel(), (unsigned)x.shape().back(), key.seed, key.step,
              (unsigned)key.op, rate, zero_last_feature ? 1 : 0, x, stds, y);
}

void accumulate_feature_std(const Tensor& pred, const Tensor& target, const Tensor& acc) {
  const char* op = "accumulate_feature_std";
  MOMP_REQUIRE(pred.rank() >= 2 && pred.shape().back() > 0, ShapeError,
               op << ": pred has shape " << shape_str(pred.shape()) << ", expected [..., C] with C > 0");
  same(op, pred, "target", target);
  const size_t cols = pred.shape().back(), rows = pred.numel() / cols;
  MOMP_REQUIRE(rows >= 2, ShapeError,
               op << ": pred has shape " << shape_str(pred.shape()) << ": " << rows
                  << " rows, the unbiased std needs at least 2");
  check_shape(op, "acc", acc, {cols});
  MOMP_REQUIRE(pred.dtype() == DType::f32 && target.dtype() == DType::f32 && acc.dtype() == DType::f32,
               ShapeError, op << ": pred, target and acc must be float32");
  MOMP_REQUIRE(pred.numel() <= UINT32_MAX, ShapeError,
               op << ": " << pred.numel() << " elements; the kernel's row index is 32-bit");
  pred.device()
      .kernel("noise", "feature_std_accumulate")
      .launch(cols, kLocal, (unsigned)rows, (unsigned)cols, pred, target, acc);
}

}  // namespace momp
