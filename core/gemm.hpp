// Matrix multiplication on the device: C = alpha * op(A) * op(B) + beta * C (+ bias[n]), single
// or batched (gemm_strided: also a separate residual in place of C, and a ReLU epilogue), and the bias
// gradient of a Linear (deterministic column sums). Kernels live in kernels/gemm.cl; the host picks the
// variant (fast path by divisibility, general fallback). Every function checks shapes (ShapeError naming
// them), enqueues and returns without waiting.
//
// A Linear with PyTorch's weight layout W [out, in] (core/ag_linear.cpp), x [rows, in]:
//   gemm_bias(x, W, b, y, false, true);      // y = x W^T + b   (NT)
//   gemm(dy, W, dx, false, false);           // dx = dy W       (NN)
//   gemm(dy, x, dW, true, false);            // dW = dy^T x     (TN), beta = 1 to accumulate
//   bias_grad(dy, db);                       // db = sum_rows dy
// trans_b costs a transpose of B into scratch (B is the small weight here); see kernels/gemm.cl.
#pragma once
#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "core/tensor.hpp"

namespace momp {

/// One GEMM operand's layout in its tensor: the row stride of the stored matrix and the element
/// strides between the matrices of a two-level batch (outer index, inner index). A stride of 0
/// shares one matrix across that batch level (one weight matrix for every head, say).
struct GemmOperand {
  size_t ld = 0;
  size_t stride_outer = 0, stride_inner = 0;
};

/// A (batched) GEMM described by sizes and strides; the matrices start at each tensor's offset.
/// op(A) is M x K: A is stored M x K (trans_a false) or K x M (true); op(B) is K x N likewise.
/// Batch z = outer * batch_inner + inner, for outer < batch_outer, inner < batch_inner.
/// The epilogue: C = act(alpha op(A) op(B) + beta R + bias) where R is C itself, or the
/// `residual` tensor given to gemm_strided (layout `r`), and act is ReLU when `relu`.
struct GemmSpec {
  size_t m = 0, n = 0, k = 0;
  bool trans_a = false, trans_b = false;
  float alpha = 1.0f, beta = 0.0f;
  size_t batch_outer = 1, batch_inner = 1;
  GemmOperand a, b, c, bias;  ///< bias.ld is unused (bias is one row of N per batch matrix)
  GemmOperand r;              ///< the residual's layout (used only with a residual tensor)
  bool relu = false;
};

/// C[M, N] = alpha * op(A) * op(B) + beta * C for 2-D tensors. beta == 0 never reads C.
/// Shapes: A [M, K] or [K, M] (trans_a), B [K, N] or [N, K] (trans_b), C [M, N].
void gemm(const Tensor& a, const Tensor& b, const Tensor& c, bool trans_a, bool trans_b, float alpha = 1.0f,
          float beta = 0.0f);

/// As gemm, plus bias[N] added to every row of C (not scaled by alpha): one Linear forward.
void gemm_bias(const Tensor& a, const Tensor& b, const Tensor& bias, const Tensor& c, bool trans_a,
               bool trans_b, float alpha = 1.0f, float beta = 0.0f);

/// Batched over the leading dimension: A [batch, M, K] (or [batch, K, M]), B [batch, K, N] (or
/// [batch, N, K]) or 2-D (one B shared by every batch), C [batch, M, N]. `bias` is optional
/// (an undefined Tensor for none): [N] shared, or [batch, N].
void gemm_batched(const Tensor& a, const Tensor& b, const Tensor& c, bool trans_a, bool trans_b,
                  float alpha = 1.0f, float beta = 0.0f, const Tensor& bias = Tensor());

/// A layer norm of A's rows fused into the product: a pre-norm Linear in a decoding step, one
/// launch instead of two. The product reads (x - mean) * rstd * gain + bias for each row x of A,
/// with mean and rstd computed as kernels/layer_norm.cl computes them, so C has the bits that
/// layer_norm then gemm would give. gain and bias hold K values per batch matrix at these
/// element strides (0: one shared by every matrix of that level).
struct GemmLayerNorm {
  Tensor gain, bias;
  size_t stride_outer = 0, stride_inner = 0;
  float eps = 0.0f;  ///< the layer norm's own (kLayerNormEps for the model's)
};

/// Whether `spec` takes a GemmLayerNorm on this device: op(A) = A and rows short enough to
/// normalise in local memory (K <= 1024; above gemm_nt_rows's 16 rows, as in a decoding step at
/// batch 32, also one register block of rows, K times the tuning's MR, in the local memory the
/// tiled kernel takes: up to 128 KB).
bool gemm_fuses_layer_norm(const GemmSpec& spec, const DeviceInfo& info);

/// The general form: sizes, transposes and strides from `spec`; `bias` optional (undefined for
/// none); `residual` optional: beta scales it (layout spec.r) instead of C, so C = residual +
/// op(A) op(B) + bias is one launch with beta 1; `layer_norm` optional, for a spec that
/// gemm_fuses_layer_norm (else ShapeError). Throws ShapeError when a matrix does not fit inside
/// its tensor.
void gemm_strided(const GemmSpec& spec, const Tensor& a, const Tensor& b, const Tensor& c,
                  const Tensor& bias = Tensor(), const Tensor& residual = Tensor(),
                  const GemmLayerNorm* layer_norm = nullptr);

/// Tensors of one shape evenly spaced in one buffer, in order (a layer's q, k and v weights,
/// declared one after the other; its decoding slab), as one operand of a GEMM batched over
/// them: `stride` from each to the next, `span` the view from the first one's element `start`
/// through the last one's end. ShapeError naming `name` otherwise.
struct GemmStack {
  Tensor span;
  size_t stride = 0;
};
GemmStack gemm_stack(const std::vector<Tensor>& parts, size_t start, const std::string& name);

/// A decode's weights held fixed: while one is alive on a device, a GEMM whose op(B) = B^T lies
/// in one of `storages` (a model's parameter buffers) transposes that B into the GEMM's k-panels
/// (kernels/gemm.cl PACK_B: each column block's K x NR floats contiguous) once and reuses the
/// copy (a GEMM on more than gemm_nt_rows's 16 rows transposes its B first). Without it a
/// decoding step at batch 32 transposes every weight it uses, each step. The scope's owner
/// promises the buffers do not change while it lives (a decode: the step model's begin() to
/// end()); one scope per device at a time.
class FrozenWeights {
 public:
  FrozenWeights(Device& device, std::vector<std::shared_ptr<Storage>> storages);
  ~FrozenWeights();
  FrozenWeights(const FrozenWeights&) = delete;
  FrozenWeights& operator=(const FrozenWeights&) = delete;

  bool holds(const Storage& storage) const;
  /// The transposed copy of a frozen operand in k-panels, made on first use: its tensor and
  /// layout.
  struct Transposed {
    Tensor t;
    GemmOperand op;
  };
  /// An operand: its storage and offset, N, K, its layout and how many matrices it has.
  using Key = std::tuple<const Storage*, size_t, size_t, size_t, size_t, size_t, size_t, size_t, size_t>;
  /// The copy an earlier GEMM of this scope made of `key`, or nullptr.
  const Transposed* find(const Key& key) const;
  void keep(const Key& key, Transposed copy) { copies_.emplace(key, std::move(copy)); }
  size_t bytes() const;  ///< device memory the copies hold

 private:
  Device& device_;
  std::vector<std::shared_ptr<Storage>> storages_;
  std::map<Key, Transposed> copies_;
};

/// db[N] = beta * db + sum over all rows of dy (dy is [..., N], flattened to rows x N).
/// Deterministic: fixed row chunks summed in order, then the chunks in order (no atomics); the
/// bits depend only on the shape.
void bias_grad(const Tensor& dy, const Tensor& db, float beta = 0.0f);

/// dg[N] = beta * dg + sum over all rows of dy * x, element by element (a per-column gain's
/// gradient; x has dy's shape). The same chunks and order as bias_grad.
void column_dot(const Tensor& dy, const Tensor& x, const Tensor& dg, float beta = 0.0f);

}  // namespace momp
