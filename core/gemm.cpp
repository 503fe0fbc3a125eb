// Host side of kernels/gemm.cl: shape checks, variant and launch-size choice, the operands'
// k-panels (a trans_b B is transposed into them), and the two-pass bias gradient.
#include "core/gemm.hpp"

#include <algorithm>
#include <sstream>

namespace momp {
namespace {

// gemm_nt_rows (kernels/gemm.cl) takes op(A) = A times op(B) = B^T up to this many rows, in
// blocks of SR = 8 rows per work-item: a decoding step's Linear layers (M = the batch) and its
// cache writes. Measured on the AVX-512 machine with this limit rebuilt at 0 and 32 (momp
// bench decode, MOMP and PT T2P): 1.2-2x faster than transposing the weight at batch 8, even at
// 16; at 32 rows 10-25% slower with the machine loaded, even (MOMP) or faster (PT) on a quiet
// one. The limit is a tuning candidate (docs/tuning.md) once momp tune times decoding shapes.
// A fused layer norm does not move it: at 32 rows with the norm fused, a batch-32 step had 16
// launches fewer and ran about 20% slower on the AVX2 machine (docs/benchmarks.md, Decoding:
// queries, keys and values in one launch). Above it the tiled kernel fuses the norm instead.
constexpr size_t kNtRowsMax = 16, kNtRowBlock = 8;
// Up to this many rows the tiled kernel walks the rows first (kernels/gemm.cl, ROWS): a
// decoding step's batch. On the AVX2 machine a batch-32 PT T2P step's 32 x 2048 x 512 products
// took about a fifth less device time that way, with their layer norm fused
// (docs/benchmarks.md, Decoding: the layer norms at batch 32).
constexpr size_t kRowsFirstMax = 64;
// gemm_nt_rows's LN_KMAX: a fused layer norm's rows live in SR * 1024 floats of local memory.
constexpr size_t kLayerNormMaxK = 1024;
// gemm's LN_LOCAL: the floats of local memory that hold a work-group's rows of a fused layer
// norm, all the device has up to 128 KB (every row of a 32-row step at K = 1024, of a 64-row one
// at the models' K <= 512), at least the 32 KB OpenCL 1.2 promises. Less splits a step's rows
// over several groups, and each reads the weights again.
size_t layer_norm_local(const DeviceInfo& info) {
  return std::max<size_t>(8192, std::min<uint64_t>(info.local_mem_bytes / 4, 32768));
}

// The longest rows the tiled kernel normalises: one register block of rows (the tuning's MR)
// must fit in its LN_LOCAL floats.
size_t tiled_layer_norm_max_k(const DeviceInfo& info) {
  return std::min(kLayerNormMaxK, layer_norm_local(info) / (size_t)info.tuning.gemm.mr);
}

// The GEMMs gemm_nt_rows runs: few rows times B^T.
bool nt_rows(const GemmSpec& s) { return s.trans_b && !s.trans_a && s.m <= kNtRowsMax; }

size_t round_up_pow2(size_t n) {
  size_t p = 1;
  while (p < n) p *= 2;
  return p;
}

// The register block, k-blocking and local sizes come from the device's tuning
// (core/gemm_tuning.hpp, docs/tuning.md); the comments give the reasons measured on the
// AVX-512 machine whose values are the shipped skylake-avx512 entry.
struct GemmVariant {
  size_t mr;    // rows per work-item
  size_t nv;    // float16 vectors per work-item
  bool edge;    // general bounds handling
  bool narrow;  // N < 16 * nv: clamped scalar B loads
};

// The tuning's block (the k-blocked variant has its own: 8 x 48 on AVX-512 loads a third less of
// A per FMA, 5-10% faster on the weight-gradient shapes), narrowed to the vectors N fills.
// Packed operands (`packed`) are padded with zeros to whole vectors, so never narrow.
GemmVariant choose_variant(const GemmTuning& t, size_t m, size_t n, bool k_blocked, bool packed) {
  GemmVariant v{};
  v.mr = (size_t)(k_blocked ? t.mr_kblocked : t.mr);
  v.nv = std::max<size_t>(1, std::min<size_t>(k_blocked ? t.nv_kblocked : t.nv, n / 16));
  v.narrow = !packed && n < 16 * v.nv;
  v.edge = n < 16 * v.nv || m % v.mr != 0 || n % (16 * v.nv) != 0;
  return v;
}

// k-blocking (kernels/gemm.cl KC) for op(A) = A^T with a long reduction (the weight gradient
// dW = dy^T x reduces over all B*T rows): without it each work-item walks A and B down
// thousands of rows with a large stride and the cache reuse between work-items is lost (0.4x of
// OpenBLAS at K = 4096). The barrier costs ~15% at K = 256, so short reductions go without.
size_t k_block(const GemmTuning& t, bool trans_a, size_t k) {
  return t.kc > 0 && trans_a && k >= (size_t)t.kc_from_k ? (size_t)t.kc : 0;
}

// A scratch copy of an operand (the trans_b transpose, the k-panels): `mat` floats for each
// distinct matrix of `op`'s batch (a batch stride of 0 shares one), rows `ld` apart.
struct ScratchOperand {
  Tensor t;
  GemmOperand op;
};
ScratchOperand batch_scratch(Device& dev, const GemmOperand& op, size_t outer, size_t inner, size_t mat,
                             size_t ld) {
  const size_t d_outer = op.stride_outer ? outer : 1, d_inner = op.stride_inner ? inner : 1;
  return {Tensor::empty(dev, {d_outer * d_inner * mat}),
          GemmOperand{ld, op.stride_outer ? d_inner * mat : 0, op.stride_inner ? mat : 0}};
}

// Local sizes from a small fixed set (PoCL compiles once per local size: docs/kernels.md, PoCL
// performance notes): dimension 0 walks up to local_cols (8) column blocks of one row block, so
// the MR rows of A stay in L1 while B streams from L2; dimension 1 takes local_rows (8) row
// blocks, halved until there are at least 4 work-groups for PoCL's threads. With k-blocking a
// taller group reuses its block of B more often, but the work-groups are few (the outputs are
// weight-sized), so dimension 1 is the one of 8, 16, 32 that minimises the busiest compute
// unit's work: ceil(groups / units) * rows of blocks per group (151 x 512 outputs: one group of
// 19 row blocks beat three of 8 by 0.88 to 0.70 of OpenBLAS). Both are then halved to fit the
// device's work-group limit (a no-op on PoCL's 4096).
Range gemm_local(const GemmTuning& t, size_t col_blocks, size_t row_blocks, bool k_blocked, size_t units,
                 size_t max_group) {
  size_t l0 = 1;
  while (l0 * 2 <= std::min<size_t>(col_blocks, t.local_cols)) l0 *= 2;
  auto groups = [&](size_t l1) { return ((col_blocks + l0 - 1) / l0) * ((row_blocks + l1 - 1) / l1); };
  size_t l1 = k_blocked ? 8 : (size_t)t.local_rows;
  if (k_blocked) {
    auto cost = [&](size_t c) { return (groups(c) + units - 1) / units * std::min(c, row_blocks); };
    for (size_t c : {16, 32})
      if (cost(c) < cost(l1) || (c == 16 && cost(c) == cost(l1))) l1 = c;
  } else {
    while (groups(l1) < 4 && (l1 > 1 || l0 > 1)) {
      if (l1 > 1)
        l1 /= 2;
      else
        l0 /= 2;
    }
  }
  while (l0 * l1 > std::max<size_t>(1, max_group)) {
    if (l1 > 1)
      l1 /= 2;
    else
      l0 /= 2;
  }
  return Range(l0, l1, 1);
}

std::string dims_str(size_t rows, size_t cols) {
  return "[" + std::to_string(rows) + ", " + std::to_string(cols) + "]";
}

// The last element an operand touches must lie inside its tensor.
void check_fits(const char* what, const Tensor& t, size_t rows, size_t cols, const GemmOperand& op,
                size_t outer, size_t inner) {
  MOMP_REQUIRE(t.defined(), ShapeError, "gemm: " << what << " is an undefined tensor");
  MOMP_REQUIRE(rows <= 1 || op.ld >= cols, ShapeError,
               "gemm: " << what << " " << dims_str(rows, cols) << " has row stride " << op.ld << " < " << cols
                        << " columns");
  if (rows == 0 || cols == 0) return;
  size_t last = (outer - 1) * op.stride_outer + (inner - 1) * op.stride_inner + (rows - 1) * op.ld + cols - 1;
  MOMP_REQUIRE(last < t.numel(), ShapeError,
               "gemm: " << what << " " << dims_str(rows, cols) << " x batch " << outer << "x" << inner
                        << " (row stride " << op.ld << ", batch strides " << op.stride_outer << ", "
                        << op.stride_inner << ") needs " << last + 1 << " elements, tensor "
                        << shape_str(t.shape()) << " has " << t.numel());
}

}  // namespace

bool gemm_fuses_layer_norm(const GemmSpec& s, const DeviceInfo& info) {
  return !s.trans_a && s.k > 0 && s.k <= (nt_rows(s) ? kLayerNormMaxK : tiled_layer_norm_max_k(info));
}

void gemm_strided(const GemmSpec& s, const Tensor& a, const Tensor& b, const Tensor& c, const Tensor& bias,
                  const Tensor& residual, const GemmLayerNorm* ln) {
  MOMP_REQUIRE(s.batch_outer >= 1 && s.batch_inner >= 1, ShapeError,
               "gemm: batch " << s.batch_outer << "x" << s.batch_inner << " is empty");
  if (s.m == 0 || s.n == 0) return;
  MOMP_REQUIRE(
      s.m < (1u << 31) && s.n < (1u << 31) && s.k < (1u << 31) && s.batch_outer * s.batch_inner < (1u << 31),
      ShapeError, "gemm: sizes M=" << s.m << " N=" << s.n << " K=" << s.k << " too large");
  const size_t outer = s.batch_outer, inner = s.batch_inner;
  if (s.k > 0) {
    check_fits("A", a, s.trans_a ? s.k : s.m, s.trans_a ? s.m : s.k, s.a, outer, inner);
    check_fits("B", b, s.trans_b ? s.n : s.k, s.trans_b ? s.k : s.n, s.b, outer, inner);
  }
  check_fits("C", c, s.m, s.n, s.c, outer, inner);
  const DeviceInfo& info = c.device().info();
  const GemmTuning& tuning = info.tuning.gemm;
  const size_t ln_local = layer_norm_local(info);
  if (ln) {
    MOMP_REQUIRE(gemm_fuses_layer_norm(s, info), ShapeError,
                 "gemm: a fused layer norm needs op(A) = A and 1 <= K <= "
                     << tiled_layer_norm_max_k(info) << " (K <= " << kLayerNormMaxK << " at most "
                     << kNtRowsMax << " rows with op(B) = B^T), got M=" << s.m << " K=" << s.k
                     << (s.trans_a ? " trans_a" : "") << (s.trans_b ? "" : " without trans_b"));
    MOMP_REQUIRE(ln->eps >= 0, ShapeError, "gemm: layer norm eps " << ln->eps << " is negative");
    const GemmOperand ln_op{s.k, ln->stride_outer, ln->stride_inner};
    check_fits("layer norm gain", ln->gain, 1, s.k, ln_op, outer, inner);
    check_fits("layer norm bias", ln->bias, 1, s.k, ln_op, outer, inner);
  }
  if (bias.defined())
    check_fits("bias", bias, 1, s.n, GemmOperand{s.n, s.bias.stride_outer, s.bias.stride_inner}, outer,
               inner);
  MOMP_REQUIRE(a.dtype() == DType::f32 && b.dtype() == DType::f32 && c.dtype() == DType::f32, ShapeError,
               "gemm: A, B and C must be f32");
  if (residual.defined()) check_fits("residual", residual, s.m, s.n, s.r, outer, inner);
  // R: what beta scales, the residual or C itself.
  const Tensor& r_t = residual.defined() ? residual : c;
  const GemmOperand& r_op = residual.defined() ? s.r : s.c;
  const Tensor& bias_t = bias.defined() ? bias : c;  // any valid buffer when there is no bias
  const Tensor& ln_gain = ln ? ln->gain : c;         // and when there is no layer norm
  const Tensor& ln_bias = ln ? ln->bias : c;

  Device& dev = c.device();
  const size_t batches = outer * inner;
  dev.counters().flops += 2ull * s.m * s.n * s.k * batches;
  dev.counters().gemm_b_bytes +=
      4ull * s.k * s.n * (s.b.stride_outer ? outer : 1) * (s.b.stride_inner ? inner : 1);
  // The profile's name for this product: the kernel, its transposes, M x N x K and the batch.
  auto label = [&](const char* kernel) {
    if (!dev.profiling()) return;
    std::ostringstream os;
    os << kernel << (s.trans_a ? " T" : " N") << (s.trans_b ? "T " : "N ") << s.m << "x" << s.n << "x" << s.k;
    if (batches > 1) os << " batch " << batches;
    dev.label_next_launch(os.str());
  };

  // Few rows times B^T (a decoding step's Linear layers): dot products along k, no transpose.
  if (nt_rows(s)) {
    label(ln ? "gemm_nt_rows+layer_norm" : "gemm_nt_rows");
    dev.kernel("gemm", "gemm_nt_rows", ln ? KernelOptions().def("LN", 1L) : KernelOptions())
        .launch(Range(s.n, (s.m + kNtRowBlock - 1) / kNtRowBlock, batches),
                Range(std::min<size_t>(64, round_up_pow2(s.n)), 1, 1), (unsigned)s.m, (unsigned)s.n,
                (unsigned)s.k, s.alpha, s.beta, (unsigned)inner, a, (uint64_t)s.a.ld,
                (uint64_t)s.a.stride_outer, (uint64_t)s.a.stride_inner, b, (uint64_t)s.b.ld,
                (uint64_t)s.b.stride_outer, (uint64_t)s.b.stride_inner, c, (uint64_t)s.c.ld,
                (uint64_t)s.c.stride_outer, (uint64_t)s.c.stride_inner, (unsigned)(bias.defined() ? 1 : 0),
                bias_t, (uint64_t)s.bias.stride_outer, (uint64_t)s.bias.stride_inner, r_t, (uint64_t)r_op.ld,
                (uint64_t)r_op.stride_outer, (uint64_t)r_op.stride_inner, (unsigned)s.relu, ln_gain, ln_bias,
                (uint64_t)(ln ? ln->stride_outer : 0), (uint64_t)(ln ? ln->stride_inner : 0),
                ln ? ln->eps : 0.0f);
    return;
  }

  const size_t kc = k_block(tuning, s.trans_a, s.k);
  // The operands the tiled kernel reads as k-panels (kernels/gemm.cl PACK_A, PACK_B: each
  // block's K x MR or K x NR floats contiguous, as OpenBLAS packs them). Read in place, a
  // block's rows lie N (or M) floats apart, which at the models' power-of-two widths puts them in
  // a few sets of L1 and L2 (docs/benchmarks.md, The GEMM's k-panels).
  // - A transposed B is written straight into its panels: the copy is made anyway.
  // - B stored [K, N] is packed in a launch of its own for an NN product above a decoding
  //   step's rows: its B is a weight, small beside the product.
  // - The k-blocked weight gradients pack op(A) and B where the tuning asks for it: on the AVX2
  //   machine 1.3-1.5x faster, copy included (The weight gradients: packed k-panels).
  const bool pack_a = tuning.pack && kc > 0;
  const bool pack_b_alone = !s.trans_a && !s.trans_b && s.k > 0 && s.m > kRowsFirstMax;
  const bool b_panels = s.k > 0 && (pack_a || pack_b_alone || s.trans_b);
  const GemmVariant v = choose_variant(tuning, s.m, s.n, kc > 0, b_panels);
  const size_t nr = 16 * v.nv;
  const size_t col_blocks = (s.n + nr - 1) / nr;
  const size_t row_blocks = (s.m + v.mr - 1) / v.mr;

  // op(B) = B^T: transpose into scratch k-panels [distinct outer, distinct inner, col_blocks, K,
  // NR] first, so the main kernel always reads B rows as vectors. The scratch returns to the
  // pool when this function returns (the in-order queue runs the GEMM before any later user of
  // the buffer), unless B is a decode's frozen weight (FrozenWeights): that copy is kept for the
  // decode.
  Tensor b_used = b;
  GemmOperand b_op = s.b;
  if (s.trans_b && s.k > 0) {
    const size_t d_outer = s.b.stride_outer ? outer : 1, d_inner = s.b.stride_inner ? inner : 1;
    FrozenWeights* frozen = dev.frozen_weights();
    if (frozen && !frozen->holds(*b.storage())) frozen = nullptr;
    const FrozenWeights::Key key{b.storage().get(), b.offset(),       s.n,     s.k,    s.b.ld,
                                 s.b.stride_outer,  s.b.stride_inner, d_outer, d_inner};
    const FrozenWeights::Transposed* kept = frozen ? frozen->find(key) : nullptr;
    if (kept) {
      b_used = kept->t;
      b_op = kept->op;
    } else {
      ScratchOperand t_b = batch_scratch(dev, s.b, outer, inner, col_blocks * nr * s.k, nr);
      label("transpose for gemm");
      dev.kernel("gemm", "transpose", KernelOptions().def("PANEL_B", (long)nr))
          .launch(Range((s.k + 15) / 16, col_blocks * nr / 16, d_outer * d_inner), Range(4, 4, 1),
                  (unsigned)s.n, (unsigned)s.k, (unsigned)d_inner, b, (uint64_t)s.b.ld,
                  (uint64_t)s.b.stride_outer, (uint64_t)s.b.stride_inner, t_b.t,
                  (uint64_t)t_b.op.stride_outer, (uint64_t)t_b.op.stride_inner);
      b_used = t_b.t;
      b_op = t_b.op;
      if (frozen) frozen->keep(key, {b_used, b_op});
    }
  }

  Range global(col_blocks, row_blocks, batches);
  Range local = gemm_local(tuning, col_blocks, row_blocks, kc > 0, std::max(1u, dev.info().compute_units),
                           dev.info().max_work_group);
  Tensor a_used = a;
  GemmOperand a_op = s.a;
  if (pack_a || pack_b_alone) {
    // Panel p of A (B) is row block (column block) p; a transposed B is in its panels already.
    const size_t a_count = pack_a ? row_blocks : 0, b_count = s.trans_b ? 0 : col_blocks;
    // Unpacked, A stays as it is (the kernel writes no A panel then).
    ScratchOperand pa = pack_a ? batch_scratch(dev, s.a, outer, inner, row_blocks * v.mr * s.k, v.mr)
                               : ScratchOperand{a, s.a};
    ScratchOperand pb = s.trans_b ? ScratchOperand{b_used, b_op}
                                  : batch_scratch(dev, b_op, outer, inner, col_blocks * nr * s.k, nr);
    label("pack for gemm");
    dev.kernel("gemm", "pack_panels", KernelOptions().def("PANEL_A", (long)v.mr).def("PANEL_B", (long)nr))
        .launch(Range(a_count + b_count, (s.k + 15) / 16, batches), Range(1, 8, 1), (unsigned)s.k,
                (unsigned)inner, (unsigned)s.m, (unsigned)a_count, a, (uint64_t)s.a.ld,
                (uint64_t)s.a.stride_outer, (uint64_t)s.a.stride_inner, pa.t, (uint64_t)pa.op.stride_outer,
                (uint64_t)pa.op.stride_inner, (unsigned)s.n, b_used, (uint64_t)b_op.ld,
                (uint64_t)b_op.stride_outer, (uint64_t)b_op.stride_inner, pb.t, (uint64_t)pb.op.stride_outer,
                (uint64_t)pb.op.stride_inner);
    a_used = pa.t;
    a_op = pa.op;
    b_used = pb.t;
    b_op = pb.op;
  }
  KernelOptions opts;
  opts.def("MR", (long)v.mr)
      .def("NV", (long)v.nv)
      .def("KU", (long)tuning.ku)
      .def("TA", s.trans_a ? 1 : 0)
      .def("EDGE", v.edge ? 1 : 0)
      .def("NARROW", v.narrow ? 1 : 0)
      .def("KC", (long)kc);
  if (pack_a) opts.def("PACK_A", 1L);
  if (b_panels) opts.def("PACK_B", 1L);
  // Few rows (a decoding step's Linears above gemm_nt_rows's 16) walk the rows first
  // (kernels/gemm.cl, ROWS), and so does a fused layer norm, whose rows a group holds.
  const bool rows_first = !s.trans_a && kc == 0 && (ln || s.m <= kRowsFirstMax);
  opts.def("ROWS", rows_first ? 1 : 0);
  if (ln) opts.def("LN", 1L).def("LN_LOCAL", (long)ln_local);
  Kernel k = dev.kernel("gemm", "gemm", opts);
  label(ln ? "gemm+layer_norm" : "gemm");
  if (rows_first) {
    // A group takes every row block (for a fused layer norm, all that fit in LN_LOCAL floats:
    // gemm_fuses_layer_norm guarantees one) and the column blocks of a matrix, split only as
    // far as the compute units need groups to share evenly (3 matrices on 2 units: 2 splits,
    // 6 groups), within the device's group limit: each column block of B is read once, and
    // each row normalised about once per matrix.
    const size_t units = std::max(1u, dev.info().compute_units);
    const size_t max_group = std::max<size_t>(1, dev.info().max_work_group);
    size_t l0 = std::min(row_blocks, max_group);
    if (ln) l0 = std::max<size_t>(1, std::min(l0, ln_local / (v.mr * s.k)));
    size_t splits = 1;
    while (splits < col_blocks && (batches * splits) % units != 0 && batches * splits < 4 * units) ++splits;
    size_t l1 = (col_blocks + splits - 1) / splits;
    while (l1 > 1 && l0 * l1 > max_group) l1 = (l1 + 1) / 2;
    global = Range(row_blocks, col_blocks, batches);
    local = Range(l0, l1, 1);
  }
  k.launch(global, local, (unsigned)s.m, (unsigned)s.n, (unsigned)s.k, s.alpha, s.beta, (unsigned)inner,
           a_used, (uint64_t)a_op.ld, (uint64_t)a_op.stride_outer, (uint64_t)a_op.stride_inner, b_used,
           (uint64_t)b_op.ld, (uint64_t)b_op.stride_outer, (uint64_t)b_op.stride_inner, c, (uint64_t)s.c.ld,
           (uint64_t)s.c.stride_outer, (uint64_t)s.c.stride_inner, (unsigned)(bias.defined() ? 1 : 0), bias_t,
           (uint64_t)s.bias.stride_outer, (uint64_t)s.bias.stride_inner, r_t, (uint64_t)r_op.ld,
           (uint64_t)r_op.stride_outer, (uint64_t)r_op.stride_inner, (unsigned)s.relu, ln_gain, ln_bias,
           (uint64_t)(ln ? ln->stride_outer : 0), (uint64_t)(ln ? ln->stride_inner : 0), ln ? ln->eps : 0.0f);
}

GemmStack gemm_stack(const std::vector<Tensor>& parts, size_t start, const std::string& name) {
  MOMP_REQUIRE(parts.size() >= 2 && parts[0].defined() && parts[1].defined(), ShapeError,
               name << ": a stack needs at least two tensors");
  const Tensor& first = parts.front();
  const size_t stride = parts[1].offset() > first.offset() ? parts[1].offset() - first.offset() : 0;
  bool even = stride >= first.numel() && start <= first.numel();
  for (size_t i = 1; i < parts.size() && even; ++i)
    even = parts[i].defined() && parts[i].storage() == first.storage() && parts[i].shape() == first.shape() &&
           parts[i].offset() == first.offset() + i * stride;
  MOMP_REQUIRE(even, ShapeError,
               name << ": the " << parts.size()
                    << " tensors must have one shape and lie evenly spaced in one "
                    << "buffer, in order (the first is " << shape_str(first.shape()) << ")");
  const Tensor& last = parts.back();
  const size_t end = last.offset() + last.numel();
  return {Tensor(first.storage(), first.offset() + start, {end - first.offset() - start}, first.dtype()),
          stride};
}

FrozenWeights::FrozenWeights(Device& device, std::vector<std::shared_ptr<Storage>> storages)
    : device_(device), storages_(std::move(storages)) {
  MOMP_REQUIRE(device_.frozen_weights_ == nullptr, Error,
               "FrozenWeights: the device already has frozen weights (one decode at a time)");
  device_.frozen_weights_ = this;
}

FrozenWeights::~FrozenWeights() { device_.frozen_weights_ = nullptr; }

bool FrozenWeights::holds(const Storage& storage) const {
  for (const auto& s : storages_)
    if (s.get() == &storage) return true;
  return false;
}

const FrozenWeights::Transposed* FrozenWeights::find(const Key& key) const {
  auto it = copies_.find(key);
  return it == copies_.end() ? nullptr : &it->second;
}

size_t FrozenWeights::bytes() const {
  size_t total = 0;
  for (const auto& kv : copies_) total += kv.second.t.numel() * 4;
  return total;
}

namespace {

// Shapes of a 2-D GEMM: throws ShapeError naming all three when they do not fit.
GemmSpec spec_2d(const char* op, const Tensor& a, const Tensor& b, const Tensor& c, bool ta, bool tb) {
  auto fail = [&](const std::string& why) {
    std::ostringstream os;
    os << op << ": A " << shape_str(a.shape()) << (ta ? "^T" : "") << " x B " << shape_str(b.shape())
       << (tb ? "^T" : "") << " -> C " << shape_str(c.shape()) << ": " << why;
    throw ShapeError(os.str());
  };
  if (a.rank() != 2 || b.rank() != 2 || c.rank() != 2) fail("A, B and C must be 2-D");
  GemmSpec s;
  s.m = ta ? a.dim(1) : a.dim(0);
  s.k = ta ? a.dim(0) : a.dim(1);
  const size_t kb = tb ? b.dim(1) : b.dim(0);
  s.n = tb ? b.dim(0) : b.dim(1);
  if (kb != s.k) fail("inner sizes differ (" + std::to_string(s.k) + " vs " + std::to_string(kb) + ")");
  if (c.dim(0) != s.m || c.dim(1) != s.n) fail("C must be " + dims_str(s.m, s.n));
  s.trans_a = ta;
  s.trans_b = tb;
  s.a.ld = a.dim(1);
  s.b.ld = b.dim(1);
  s.c.ld = c.dim(1);
  return s;
}

}  // namespace

void gemm(const Tensor& a, const Tensor& b, const Tensor& c, bool trans_a, bool trans_b, float alpha,
          float beta) {
  GemmSpec s = spec_2d("gemm", a, b, c, trans_a, trans_b);
  s.alpha = alpha;
  s.beta = beta;
  gemm_strided(s, a, b, c);
}

void gemm_bias(const Tensor& a, const Tensor& b, const Tensor& bias, const Tensor& c, bool trans_a,
               bool trans_b, float alpha, float beta) {
  GemmSpec s = spec_2d("gemm_bias", a, b, c, trans_a, trans_b);
  MOMP_REQUIRE(bias.defined() && bias.rank() == 1 && bias.dim(0) == s.n, ShapeError,
               "gemm_bias: bias " << (bias.defined() ? shape_str(bias.shape()) : "(undefined)")
                                  << " must be [" << s.n << "] for C " << shape_str(c.shape()));
  s.alpha = alpha;
  s.beta = beta;
  gemm_strided(s, a, b, c, bias);
}

void gemm_batched(const Tensor& a, const Tensor& b, const Tensor& c, bool ta, bool tb, float alpha,
                  float beta, const Tensor& bias) {
  auto fail = [&](const std::string& why) {
    std::ostringstream os;
    os << "gemm_batched: A " << shape_str(a.shape()) << (ta ? "^T" : "") << " x B " << shape_str(b.shape())
       << (tb ? "^T" : "") << " -> C " << shape_str(c.shape());
    if (bias.defined()) os << " + bias " << shape_str(bias.shape());
    os << ": " << why;
    throw ShapeError(os.str());
  };
  if (a.rank() != 3 || c.rank() != 3) fail("A and C must be 3-D [batch, rows, cols]");
  if (b.rank() != 3 && b.rank() != 2) fail("B must be 3-D, or 2-D to share it across the batch");
  const size_t batch = a.dim(0);
  if (c.dim(0) != batch) fail("batch sizes differ");
  if (b.rank() == 3 && b.dim(0) != batch) fail("batch sizes differ");
  const size_t br = b.rank() - 2;  // index of B's row dimension
  GemmSpec s;
  s.m = ta ? a.dim(2) : a.dim(1);
  s.k = ta ? a.dim(1) : a.dim(2);
  const size_t kb = tb ? b.dim(br + 1) : b.dim(br);
  s.n = tb ? b.dim(br) : b.dim(br + 1);
  if (kb != s.k) fail("inner sizes differ (" + std::to_string(s.k) + " vs " + std::to_string(kb) + ")");
  if (c.dim(1) != s.m || c.dim(2) != s.n)
    fail("C must be [" + std::to_string(batch) + ", " + std::to_string(s.m) + ", " + std::to_string(s.n) +
         "]");
  if (bias.defined()) {
    bool shared = bias.rank() == 1 && bias.dim(0) == s.n;
    bool per_batch = bias.rank() == 2 && bias.dim(0) == batch && bias.dim(1) == s.n;
    if (!shared && !per_batch)
      fail("bias must be [" + std::to_string(s.n) + "] or [" + std::to_string(batch) + ", " +
           std::to_string(s.n) + "]");
    s.bias.stride_outer = per_batch ? s.n : 0;
  }
  s.trans_a = ta;
  s.trans_b = tb;
  s.alpha = alpha;
  s.beta = beta;
  s.batch_outer = batch;
  s.a = GemmOperand{a.dim(2), a.dim(1) * a.dim(2), 0};
  s.b = GemmOperand{b.dim(br + 1), b.rank() == 3 ? b.dim(1) * b.dim(2) : 0, 0};
  s.c = GemmOperand{c.dim(2), c.dim(1) * c.dim(2), 0};
  gemm_strided(s, a, b, c, bias);
}

namespace {

// db = beta * db + column sums of dy (times w element by element when w is defined): fixed row
// chunks summed in order, then the chunks in order.
void column_reduce(const char* op, const Tensor& dy, const Tensor& w, const Tensor& db, float beta) {
  MOMP_REQUIRE(dy.rank() >= 1 && db.rank() == 1 && db.dim(0) == dy.dim(dy.rank() - 1), ShapeError,
               op << ": dy " << shape_str(dy.shape()) << " and db " << shape_str(db.shape())
                  << ": db must be [last dimension of dy]");
  if (w.defined())
    MOMP_REQUIRE(w.shape() == dy.shape(), ShapeError,
                 op << ": x " << shape_str(w.shape()) << " must have dy's shape " << shape_str(dy.shape()));
  const size_t cols = db.dim(0);
  const size_t rows = cols ? dy.numel() / cols : 0;
  if (cols == 0) return;
  Device& dev = db.device();
  Kernel k = dev.kernel("gemm", "column_sums");
  const size_t col_blocks = (cols + 15) / 16;
  const unsigned with_w = w.defined() ? 1 : 0;
  const Tensor& w_t = w.defined() ? w : dy;  // any valid buffer without w
  // Row chunks fixed by the shape alone: at most 64 chunks of at least 64 rows.
  const size_t chunk = std::max<size_t>(64, (rows + 63) / 64);
  const size_t parts = rows ? (rows + chunk - 1) / chunk : 0;
  if (parts <= 1) {
    if (rows == 0) {  // an empty sum: db = beta * db
      Tensor zero = Tensor::zeros(dev, {1, cols});
      k.launch(Range(col_blocks, 1), Range(1, 1), 1u, (unsigned)cols, 1u, zero, (uint64_t)cols, 0u, zero,
               beta, db, (uint64_t)cols);
      return;
    }
    k.launch(Range(col_blocks, 1), Range(1, 1), (unsigned)rows, (unsigned)cols, (unsigned)rows, dy,
             (uint64_t)cols, with_w, w_t, beta, db, (uint64_t)cols);
    return;
  }
  Tensor partial = Tensor::empty(dev, {parts, cols});
  k.launch(Range(col_blocks, parts), Range(1, 8), (unsigned)rows, (unsigned)cols, (unsigned)chunk, dy,
           (uint64_t)cols, with_w, w_t, 0.0f, partial, (uint64_t)cols);
  k.launch(Range(col_blocks, 1), Range(1, 1), (unsigned)parts, (unsigned)cols, (unsigned)parts, partial,
           (uint64_t)cols, 0u, partial, beta, db, (uint64_t)cols);
}

}  // namespace

void bias_grad(const Tensor& dy, const Tensor& db, float beta) {
  column_reduce("bias_grad", dy, Tensor(), db, beta);
}

void column_dot(const Tensor& dy, const Tensor& x, const Tensor& dg, float beta) {
  column_reduce("column_dot", dy, x, dg, beta);
}

}  // namespace momp
