#include "core/attention.hpp"

#include <cmath>

#include "core/basic_ops.hpp"

namespace momp {

namespace {

// Fixed 1-D groups (PoCL compiles once per local size): small ones, so that causal rows of
// unequal work spread over the threads.
constexpr size_t kLocalRows = 8, kLocalTiles = 4;
constexpr size_t kLanes = 16;        // query rows (keys) per tile work-item: LANES in the kernel
constexpr size_t kMaxHeadDim = 256;  // a dk/dv tile holds 4 * 16 * dh floats privately

struct Dims {
  size_t B = 0, Tq = 0, Tk = 0, H = 0, dh = 0;
};

void check_lengths(const char* op, const char* what, const Tensor& t, size_t B) {
  if (!t.defined()) return;
  MOMP_REQUIRE(t.dtype() == DType::i32, ShapeError,
               op << ": " << what << " must be int32, it is " << dtype_name(t.dtype()));
  check_shape(op, what, t, {B});
}

Dims check_inputs(const char* op, const Tensor& q, const Tensor& k, const Tensor& v,
                  const AttentionOptions& opt, const AttentionDropout& drop) {
  MOMP_REQUIRE(q.rank() == 3, ShapeError,
               op << ": q has shape " << shape_str(q.shape()) << ", expected [B, Tq, H*dh]");
  MOMP_REQUIRE(k.rank() == 3, ShapeError,
               op << ": k has shape " << shape_str(k.shape()) << ", expected [B, Tk, H*dh]");
  Dims d;
  d.B = q.dim(0);
  d.Tq = q.dim(1);
  d.Tk = k.dim(1);
  d.H = opt.heads;
  const size_t C = q.dim(2);
  MOMP_REQUIRE(d.H >= 1 && C % d.H == 0 && C / d.H >= 1, ShapeError,
               op << ": q's last dimension " << C << " is not a multiple of heads = " << d.H);
  d.dh = C / d.H;
  MOMP_REQUIRE(d.dh <= kMaxHeadDim, ShapeError, op << ": head size " << d.dh << " exceeds " << kMaxHeadDim);
  check_shape(op, "k", k, {d.B, d.Tk, C});
  check_shape(op, "v", v, {d.B, d.Tk, C});
  check_lengths(op, "key_lengths", opt.key_lengths, d.B);
  check_lengths(op, "query_lengths", opt.query_lengths, d.B);
  MOMP_CHECK(drop.p >= 0.0f && drop.p < 1.0f, op << ": dropout p = " << drop.p << " not in [0, 1)");
  // The Philox element index r * Tk4 + j is 32 bits (kernels/philox.h).
  MOMP_CHECK(drop.p == 0.0f || (double)d.B * d.H * d.Tq * (d.Tk + 3) < 4294967296.0,
             op << ": too many attention weights for the 32-bit dropout counter");
  return d;
}

size_t vector_width(size_t dh) {
  for (size_t w : {16, 8, 4, 2})
    if (dh % w == 0) return w;
  return 1;
}

// One program per (head size, heads, dropout on/off); the tunables are fixed (docs/attention.md).
Kernel attention_kernel(Device& device, const char* name, const Dims& d, bool dropout) {
  KernelOptions o;
  o.def("DH", (long)d.dh).def("HEADS", (long)d.H).def("VW", (long)vector_width(d.dh));
  o.def("KB", 8L).def("KBQ", 4L).def("QB", 4L).def("DROPOUT", dropout ? 1L : 0L);
  return device.kernel("attention", name, o);
}

size_t tiles(size_t n) { return (n + kLanes - 1) / kLanes; }

// g = beta * g; beta 0 writes zeros without reading g (which may be uninitialised).
void scale_in_place(const Tensor& g, float beta) {
  if (!g.defined() || g.numel() == 0 || beta == 1.0f) return;
  if (beta == 0.0f)
    g.fill_zero();
  else
    scale(g, beta, g);
}

// A tensor, or a stand-in buffer when it is undefined (then never read: its flag is 0).
const Tensor& or_dummy(const Tensor& t, const Tensor& dummy) { return t.defined() ? t : dummy; }

// The arguments every attention kernel starts with: sizes, masks and the dropout key.
struct CommonArgs {
  unsigned B, Tq, Tk, q_offset;
  int causal;
  float scale;
  int use_klen;
  Tensor klen;
  int use_qlen;
  Tensor qlen;
  float p_drop, keep_scale;
  uint64_t seed, step;
  unsigned op;
};

CommonArgs common_args(const Dims& d, const AttentionOptions& opt, const AttentionDropout& drop,
                       const Tensor& dummy) {
  const bool dropout = drop.p > 0.0f;
  return {(unsigned)d.B,
          (unsigned)d.Tq,
          (unsigned)d.Tk,
          (unsigned)opt.query_offset,
          opt.causal ? 1 : 0,
          attention_scale(opt, d.dh),
          opt.key_lengths.defined() ? 1 : 0,
          or_dummy(opt.key_lengths, dummy),
          opt.query_lengths.defined() ? 1 : 0,
          or_dummy(opt.query_lengths, dummy),
          drop.p,
          dropout ? 1.0f / (1.0f - drop.p) : 1.0f,
          drop.seed,
          drop.step,
          drop.op};
}

// Found by Kernel::launch through argument-dependent lookup (like the Tensor overload), so
// each launch below lists only its own arguments after these.
void set_kernel_arg(cl_kernel k, cl_uint& i, const CommonArgs& a) {
  for (unsigned x : {a.B, a.Tq, a.Tk, a.q_offset}) momp::set_kernel_arg(k, i, x);
  momp::set_kernel_arg(k, i, a.causal);
  momp::set_kernel_arg(k, i, a.scale);
  momp::set_kernel_arg(k, i, a.use_klen);
  momp::set_kernel_arg(k, i, a.klen);
  momp::set_kernel_arg(k, i, a.use_qlen);
  momp::set_kernel_arg(k, i, a.qlen);
  momp::set_kernel_arg(k, i, a.p_drop);
  momp::set_kernel_arg(k, i, a.keep_scale);
  momp::set_kernel_arg(k, i, a.seed);
  momp::set_kernel_arg(k, i, a.step);
  momp::set_kernel_arg(k, i, a.op);
}

/// The counted products of one attention forward: QK^T and PV over the (query, key) pairs the
/// mask lets through (causal: query t sees keys up to query_offset + t), 2 flops each per head
/// dimension.
uint64_t attention_forward_flops(const Dims& d, const AttentionOptions& opt) {
  uint64_t pairs = (uint64_t)d.Tq * d.Tk;
  if (opt.causal) {
    pairs = 0;
    for (size_t t = 0; t < d.Tq; ++t) pairs += std::min<uint64_t>(d.Tk, opt.query_offset + t + 1);
  }
  return 4ull * d.B * d.H * pairs * d.dh;
}

}  // namespace

float attention_scale(const AttentionOptions& opt, size_t head_dim) {
  return opt.scale != 0.0f ? opt.scale : 1.0f / std::sqrt((float)head_dim);
}

void attention_forward(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionOptions& opt,
                       const AttentionDropout& drop, const Tensor& out, const Tensor& lse) {
  const Dims d = check_inputs("attention_forward", q, k, v, opt, drop);
  check_shape("attention_forward", "out", out, q.shape());
  if (lse.defined()) check_shape("attention_forward", "lse", lse, {d.B, d.H, d.Tq});
  if (d.B * d.H * d.Tq == 0) return;
  // Tiles of 16 query rows, or one row per work-item when there are too few rows to fill a
  // tile (KV-cache decoding).
  const bool by_rows = d.Tq < kLanes;
  const size_t row = d.H * d.dh, q_bs = opt.query_batch_stride ? opt.query_batch_stride : d.Tq * row;
  MOMP_REQUIRE(q_bs >= d.Tq * row && 4 * (q.offset() + (d.B - 1) * q_bs + d.Tq * row) <= q.storage()->bytes(),
               ShapeError,
               "attention_forward: queries " << shape_str(q.shape()) << " at a sentence stride of " << q_bs
                                             << " overlap or run past their buffer");
  q.device().counters().flops += attention_forward_flops(d, opt);
  attention_kernel(q.device(), by_rows ? "attention_forward_rows" : "attention_forward", d, drop.p > 0.0f)
      .launch(by_rows ? d.B * d.H * d.Tq : d.B * d.H * tiles(d.Tq), by_rows ? kLocalRows : kLocalTiles,
              common_args(d, opt, drop, q), q, (uint64_t)q_bs, k, v, out, lse.defined() ? 1 : 0,
              or_dummy(lse, out));
}

void attention_backward(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& out,
                        const Tensor& lse, const Tensor& dout, const AttentionOptions& opt,
                        const AttentionDropout& drop, const Tensor& dq, float beta_q, const Tensor& dk,
                        float beta_k, const Tensor& dv, float beta_v) {
  const char* op = "attention_backward";
  const Dims d = check_inputs(op, q, k, v, opt, drop);
  MOMP_REQUIRE(opt.query_batch_stride == 0, ShapeError,
               op << ": a query sentence stride is forward-only (decoding), got " << opt.query_batch_stride);
  check_shape(op, "out", out, q.shape());
  check_shape(op, "dout", dout, q.shape());
  check_shape(op, "lse", lse, {d.B, d.H, d.Tq});
  if (dq.defined()) check_shape(op, "dq", dq, q.shape());
  if (dk.defined()) check_shape(op, "dk", dk, k.shape());
  if (dv.defined()) check_shape(op, "dv", dv, v.shape());
  const bool want_kv = dk.defined() || dv.defined();
  if (d.B * d.H * d.Tq == 0 || (!dq.defined() && !want_kv)) {
    // No query rows: a wanted dk or dv is beta * itself (dq is empty).
    scale_in_place(dk, beta_k);
    scale_in_place(dv, beta_v);
    return;
  }
  Device& device = q.device();
  device.counters().flops += 2 * attention_forward_flops(d, opt);
  const bool dropout = drop.p > 0.0f;
  const CommonArgs common = common_args(d, opt, drop, q);
  Tensor delta = Tensor::empty(device, {d.B, d.H, d.Tq});
  attention_kernel(device, "attention_backward_dq", d, dropout)
      .launch(d.B * d.H * tiles(d.Tq), kLocalTiles, common, q, k, v, out, dout, lse, delta,
              dq.defined() ? 1 : 0, beta_q, or_dummy(dq, delta));
  if (!want_kv || d.Tk == 0) return;
  attention_kernel(device, "attention_backward_dkdv", d, dropout)
      .launch(d.B * d.H * tiles(d.Tk), kLocalTiles, common, q, k, v, dout, lse, delta, dk.defined() ? 1 : 0,
              beta_k, or_dummy(dk, delta), dv.defined() ? 1 : 0, beta_v, or_dummy(dv, delta));
}

}  // namespace momp
