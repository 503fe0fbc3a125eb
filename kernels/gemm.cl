// GEMM: C = act(alpha * op(A) * op(B) + beta * R (+ bias[n])) with R = C or a separate
// residual operand and act = ReLU or none (a Linear's epilogues), batched over a two-level
// batch index z = outer * inner_count + inner (attention heads, experts), and the helpers it needs:
// the k-panels of its operands (pack_panels, and a batched transpose into them for op(B) = B^T)
// and deterministic column sums (the bias gradient of a Linear).
//
// CPU-shaped for PoCL (docs/kernels.md, PoCL performance notes): each work-item keeps an
// MR x 16*NV block of C in registers, with A broadcast from memory and B read as float16 rows; no
// __local memory, no barriers, inner loops unrolled. PoCL runs a work-group's items in a loop on
// one thread, so consecutive items (dimension 0 = column blocks) reuse the same rows of A from L1.
// Tunables (-D, set by core/gemm.cpp):
//   MR     rows of C per work-item (default 8)
//   NV     float16 column vectors per work-item (default 2: 32 columns)
//   KU     unroll factor of the k loop (default 8)
//   TA     0: A stored [M, K] (row stride lda); 1: A stored [K, M] (op(A) = A^T)
//   EDGE   0: fast path, requires M % MR == 0 and N % (16*NV) == 0;
//          1: any M, N >= 1; the last block in each direction is shifted back inside the matrix
//             (overlapping its neighbour) and stores only its own elements
//   NARROW 1 when N < 16*NV (with EDGE): B is read with clamped scalar loads
//   KC     0, or k-block size: a barrier after every KC steps keeps a work-group in step
//   ROWS   1: dimension 0 walks row blocks and dimension 1 column blocks (few rows, TA 0: a
//          decoding step's Linears at more rows than gemm_nt_rows takes): a work-group holds
//          every row and consecutive items share a column block of B from L1, so B (the
//          weights) is read from memory once per product, not once per group of rows
//   LN     1: A's rows are layer-normalised first (a decoding step's pre-norm Linear), once
//          per work-group into local memory; TA 0 only, and in gemm implies ROWS (a group
//          holds the rows it normalises)
//   PACK_B 1: B is k-panels (pack_panels or transpose below): the NR columns of B a work-item
//          reads are K x NR contiguous floats from B + n0 * K, padded with zeros to whole
//          panels; the host passes ldb = NR. Read in place, B's rows lie a few KB apart and fall
//          into the same few sets of L1 and L2, so a block of them does not stay in cache
//          (docs/benchmarks.md, The GEMM's k-panels). 0: B stored [K, N], row stride ldb
//   PACK_A 1: A likewise (TA 1 only, with PACK_B for the weight gradients): the MR columns of
//          op(A)^T a work-item reads are K x MR contiguous floats from A + m0 * K (lda = MR)
// op(B) = B^T is always transposed into B's k-panels first, except for few rows of A, which
// gemm_nt_rows below multiplies without the transpose (core/gemm.cpp chooses the layouts).
// A GPU wants a different shape: float4 vectors, 16x16 work-groups and A/B tiles in __local
// memory (coalesced loads); none of that helps PoCL, which is why it is not here.
#include "common.h"
#include "vec.h"  // VW 8: layer_norm_stats as layer_norm_forward runs it
#include "layer_norm.h"

#ifndef MR
#define MR 8
#endif
#ifndef NV
#define NV 2
#endif
#ifndef KU
#define KU 8
#endif
#ifndef TA
#define TA 0
#endif
#ifndef EDGE
#define EDGE 0
#endif
#ifndef NARROW
#define NARROW 0
#endif
#ifndef KC
#define KC 0
#endif
#ifndef LN
#define LN 0
#endif
#ifndef ROWS
#define ROWS 0
#endif
#ifndef PACK_A
#define PACK_A 0
#endif
#ifndef PACK_B
#define PACK_B 0
#endif
#if PACK_A && (!TA || ROWS)
#error "packed k-panels of A are for op(A) = A^T, column blocks first"
#endif
#if PACK_B && NARROW
#error "packed k-panels of B are whole column vectors"
#endif
#if LN && TA
#error "a fused layer norm normalises rows of A stored [M, K] (TA 0)"
#endif
// Floats of local memory a fused layer norm's rows take in gemm (set by core/gemm.cpp from the
// device's local memory); the host keeps a work-group's rows times K within it.
#ifndef LN_LOCAL
#define LN_LOCAL 8192
#endif

#define NR (16 * NV)

// Work-item (x, y, z): columns [x*NR, x*NR + NR), rows [y*MR, y*MR + MR), batch matrix z
// ((y, x, z) with ROWS). Strides are in elements; so/si are the outer/inner batch strides of each
// operand.
__kernel void gemm(const uint M, const uint N, const uint K, const float alpha, const float beta,
                   const uint inner_count,
                   CTENSOR(float, a), const ulong lda, const ulong a_so, const ulong a_si,
                   CTENSOR(float, b), const ulong ldb, const ulong b_so, const ulong b_si,
                   TENSOR(float, c), const ulong ldc, const ulong c_so, const ulong c_si,
                   const uint has_bias, CTENSOR(float, bias), const ulong bias_so,
                   const ulong bias_si, CTENSOR(float, r), const ulong ldr, const ulong r_so,
                   const ulong r_si, const uint relu, CTENSOR(float, ln_gain), CTENSOR(float, ln_bias),
                   const ulong ln_so, const ulong ln_si, const float ln_eps) {
#if ROWS || LN
#define ROW_DIM 0
#define COL_DIM 1
#else
#define ROW_DIM 1
#define COL_DIM 0
#endif
#if LN
  // The rows [lo, hi) that this work-group's items read (the edge block shifted back as
  // below), normalised once into local memory by its first item: the same bits as a layer
  // norm launch (kernels/layer_norm.h); every item then reads A from there, at row stride K.
  // First, before anything else, so that no value but lo lives across the barrier (PoCL keeps
  // such values per work-item in memory).
  __local float xn[LN_LOCAL];
  const uint g_m0 = get_group_id(ROW_DIM) * get_local_size(ROW_DIM) * MR;
  const uint lo = M >= MR ? min(g_m0, M - MR) : 0;
  if (get_local_id(0) == 0 && get_local_id(1) == 0) {
    const uint hi = min(M, g_m0 + (uint)get_local_size(ROW_DIM) * MR);
    const ulong zo = get_global_id(2) / inner_count, zi = get_global_id(2) % inner_count;
    layer_norm_rows_local(AT(a) + zo * a_so + zi * a_si + (ulong)lo * lda, lda, hi - lo, K,
                          AT(ln_gain) + zo * ln_so + zi * ln_si, AT(ln_bias) + zo * ln_so + zi * ln_si,
                          ln_eps, xn);
  }
  barrier(CLK_LOCAL_MEM_FENCE);
#endif
  const uint n0 = get_global_id(COL_DIM) * NR;
  const uint m0 = get_global_id(ROW_DIM) * MR;
#if KC
  // Work-items past the matrix still reach every barrier; they compute nothing.
  const bool active = n0 < N && m0 < M;
#else
  if (n0 >= N || m0 >= M) return;
#endif
  const uint z = get_global_id(2);
  const ulong zo = z / inner_count, zi = z % inner_count;

  // Shift the last blocks back inside the matrix; the overlapping part belongs to the
  // neighbour block, which computes the same values in the same order. (The panels are padded:
  // a packed block needs no shift, and it too stores only its own elements.)
#if EDGE && !PACK_A
  const uint me = M >= MR ? min(m0, M - MR) : 0;
#else
  const uint me = m0;
#endif
#if EDGE && !PACK_B
  const uint ne = N >= NR ? min(n0, N - NR) : 0;
#else
  const uint ne = n0;
#endif

#if PACK_B
  __global const float* B = AT(b) + zo * b_so + zi * b_si + (ulong)ne * K;
#else
  __global const float* B = AT(b) + zo * b_so + zi * b_si + ne;
#endif
#if LN
#define A_SPACE __local
#define A_LD K
  __local const float* A = xn + (me - lo) * K;
#else
#define A_SPACE __global
#define A_LD lda
#endif
  // A starts at row `me`; aoff[r] is the offset of row me + r from there (clamped when M < MR,
  // so every load stays inside the matrix): r * lda (K for LN) for TA 0, r for TA 1.
#if PACK_A
  __global const float* A = AT(a) + zo * a_so + zi * a_si + (ulong)me * K;
#elif TA
  __global const float* A = AT(a) + zo * a_so + zi * a_si + me;
#elif !LN
  __global const float* A = AT(a) + zo * a_so + zi * a_si + (ulong)me * lda;
#endif
  ulong aoff[MR];
#pragma unroll
  for (int r = 0; r < MR; ++r) {
#if EDGE && !PACK_A
    const ulong dr = min(me + r, M - 1) - me;
#else
    const ulong dr = r;
#endif
#if TA
    aoff[r] = dr;
#else
    aoff[r] = dr * A_LD;
#endif
  }
#if !TA
  A_SPACE const float* ar[MR];
#pragma unroll
  for (int r = 0; r < MR; ++r) ar[r] = A + aoff[r];
#endif
#if NARROW
  uint bcol[NR];
#pragma unroll
  for (int j = 0; j < NR; ++j) bcol[j] = min((uint)j, N - 1);
#endif

  float16 acc[MR][NV];
#pragma unroll
  for (int r = 0; r < MR; ++r)
#pragma unroll
    for (int v = 0; v < NV; ++v) acc[r][v] = (float16)(0.0f);

  // One k step: a row of B as NV float16 (B then moves to the next row), MR broadcasts of A
  // (element (r, k) at ar[r][u] with the row pointers moved by KU per block for TA 0, at
  // A[aoff[r]] with A moved by lda per step for TA 1), MR * NV vector FMAs. Pointers are
  // bumped rather than indexed so that every load is one addressing mode (register +
  // constant): 229 instructions per 128 FMAs at MR 8, NV 2, KU 8 (indexing gave 287, with an
  // add per load; the first version an imul and an lea per load).
#if NARROW
#define LOAD_B(bv)                                                         \
  {                                                                        \
    float tmp[NR];                                                         \
    _Pragma("unroll") for (int j = 0; j < NR; ++j) tmp[j] = B[bcol[j]];    \
    _Pragma("unroll") for (int v = 0; v < NV; ++v) bv[v] = vload16(v, tmp); \
  }
#else
#define LOAD_B(bv) _Pragma("unroll") for (int v = 0; v < NV; ++v) bv[v] = vload16(v, B);
#endif
#if TA
#define A_AT(r, u) A[aoff[r]]
#define A_STEP() A += lda
#else
#define A_AT(r, u) ar[r][u]
#define A_STEP()
#endif
#define K_STEP(u)                                                                        \
  {                                                                                      \
    float16 bv[NV];                                                                      \
    LOAD_B(bv)                                                                           \
    B += ldb;                                                                            \
    _Pragma("unroll") for (int r = 0; r < MR; ++r) {                                     \
      const float av = A_AT(r, u);                                                       \
      _Pragma("unroll") for (int v = 0; v < NV; ++v) acc[r][v] = fma((float16)(av), bv[v], acc[r][v]); \
    }                                                                                    \
    A_STEP();                                                                            \
  }
  // Steps [k0, k1), unrolled by hand (KU steps per iteration, then the remainder): `#pragma
  // unroll KU` on a loop with a run-time trip count is not applied by PoCL's LLVM.
#if TA
#define A_BLOCK_STEP()
#define A_TAIL_STEP()
#else
#define A_TAIL_STEP() _Pragma("unroll") for (int r = 0; r < MR; ++r) ar[r] += 1
#define A_BLOCK_STEP() _Pragma("unroll") for (int r = 0; r < MR; ++r) ar[r] += KU
#endif
#define K_RANGE(k0, k1)                                          \
  {                                                              \
    uint k = (k0);                                               \
    for (; k + KU <= (k1); k += KU) {                            \
      _Pragma("unroll") for (uint u = 0; u < KU; ++u) K_STEP(u)  \
      A_BLOCK_STEP();                                            \
    }                                                            \
    for (; k < (k1); ++k) {                                      \
      K_STEP(0)                                                  \
      A_TAIL_STEP();                                             \
    }                                                            \
  }
#if KC
  // Blocks of KC steps with a barrier after each, so that all items of a work-group work on
  // the same rows of B (and columns of A) at the same time and find them in cache.
  for (uint kc = 0; kc < K; kc += KC) {
    const uint kend = min(K, kc + KC);
    if (active) K_RANGE(kc, kend)
    barrier(CLK_GLOBAL_MEM_FENCE);
  }
  if (!active) return;
#else
  K_RANGE(0, K)
#endif

  __global float* C = AT(c) + zo * c_so + zi * c_si;
  __global const float* R = AT(r) + zo * r_so + zi * r_si;
  __global const float* bias = AT(bias) + zo * bias_so + zi * bias_si;
#if EDGE
  const bool full = ne == n0 && n0 + NR <= N;
#endif
#pragma unroll
  for (int r = 0; r < MR; ++r) {
    const uint row = me + r;
#if EDGE
    if (row < m0 || row >= M) continue;
#endif
    __global float* Cr = C + (ulong)row * ldc + ne;
    __global const float* Rr = R + (ulong)row * ldr + ne;
#if EDGE
    if (!full) {
      // Scalar stores of this block's own columns only.
      float vals[NR];
#pragma unroll
      for (int v = 0; v < NV; ++v) vstore16(acc[r][v], v, vals);
      for (uint j = 0; j < NR; ++j) {
        const uint col = ne + j;
        if (col < n0 || col >= N) continue;
        float y = alpha * vals[j];
        if (beta != 0.0f) y += beta * Rr[j];
        if (has_bias) y += bias[col];
        Cr[j] = relu ? fmax(y, 0.0f) : y;
      }
      continue;
    }
#endif
#pragma unroll
    for (int v = 0; v < NV; ++v) {
      float16 y = alpha * acc[r][v];
      if (beta != 0.0f) y += beta * vload16(v, Rr);  // beta == 0 never reads R
      if (has_bias) y += vload16(v, bias + ne);
      vstore16(relu ? fmax(y, (float16)(0.0f)) : y, v, Cr);
    }
  }
}

// Few rows with op(B) = B^T (a decoding step's Linear: x [M, K] times W [N, K]^T with M the
// batch): dot products of A's and B's rows, both read along k, so B needs no transpose (which
// for such an M costs more than the product, and a launch). Work-item (n, row block, z):
// C[m, n] for the SR rows of its block; each dot product is two float16 partial sums over k,
// summed in a fixed tree, then the scalar tail: the same order on every run. The epilogue is
// gemm's. With LN (a decoding step's pre-norm Linear) A's rows are layer-normalised first,
// once per work-group, into local memory.
#define SR 8
// The longest row a fused layer norm takes (core/gemm.cpp, gemm_fuses_layer_norm): its rows are
// normalised into SR * LN_KMAX floats of local memory (32 KB).
#define LN_KMAX 1024
__kernel void gemm_nt_rows(const uint M, const uint N, const uint K, const float alpha, const float beta,
                           const uint inner_count,
                           CTENSOR(float, a), const ulong lda, const ulong a_so, const ulong a_si,
                           CTENSOR(float, b), const ulong ldb, const ulong b_so, const ulong b_si,
                           TENSOR(float, c), const ulong ldc, const ulong c_so, const ulong c_si,
                           const uint has_bias, CTENSOR(float, bias), const ulong bias_so,
                           const ulong bias_si, CTENSOR(float, r), const ulong ldr, const ulong r_so,
                           const ulong r_si, const uint relu, CTENSOR(float, ln_gain),
                           CTENSOR(float, ln_bias), const ulong ln_so, const ulong ln_si,
                           const float ln_eps) {
  const uint n = get_global_id(0);
  const uint m0 = get_global_id(1) * SR;
#if LN
  if (m0 >= M) return;  // the whole work-group: it spans columns only (the barrier below)
#else
  if (n >= N || m0 >= M) return;
#endif
  const uint z = get_global_id(2);
  const ulong zo = z / inner_count, zi = z % inner_count;
  __global const float* A = AT(a) + zo * a_so + zi * a_si + (ulong)m0 * lda;
  __global const float* Bn = AT(b) + zo * b_so + zi * b_si + (ulong)n * ldb;
  const uint rows = min((uint)SR, M - m0);
#if LN
  // The block's rows, normalised once per work-group into local memory (every item of a group
  // has the same rows: the group spans columns only) with layer_norm_forward's statistics and
  // formula (kernels/layer_norm.h): each normalised element, and so the product, has the bits a
  // separate layer norm launch would have given.
  __local float xn[SR * LN_KMAX];
  if (get_local_id(0) == 0)
    layer_norm_rows_local(A, lda, rows, K, AT(ln_gain) + zo * ln_so + zi * ln_si,
                          AT(ln_bias) + zo * ln_so + zi * ln_si, ln_eps, xn);
  barrier(CLK_LOCAL_MEM_FENCE);
  if (n >= N) return;
#define A_VEC(r, k) vload16(0, xn + (r) * K + (k))
#define A_ELEM(r, k) xn[(r) * K + (k)]
#else
#define A_VEC(r, k) vload16(0, A + (ulong)(r) * lda + (k))
#define A_ELEM(r, k) A[(ulong)(r) * lda + (k)]
#endif
  // Two independent float16 partial sums per row: one accumulator alone waits on the latency of
  // its previous add every step.
  float16 acc0[SR], acc1[SR];
#pragma unroll
  for (int r = 0; r < SR; ++r) acc0[r] = acc1[r] = (float16)(0.0f);
  const uint k32 = K / 32 * 32;
  for (uint k = 0; k < k32; k += 32) {
    const float16 b0 = vload16(0, Bn + k), b1 = vload16(0, Bn + k + 16);
#pragma unroll
    for (int r = 0; r < SR; ++r)
      if ((uint)r < rows) {
        acc0[r] += A_VEC(r, k) * b0;
        acc1[r] += A_VEC(r, k + 16) * b1;
      }
  }
  __global float* C = AT(c) + zo * c_so + zi * c_si;
  __global const float* R = AT(r) + zo * r_so + zi * r_si;
  __global const float* bias = AT(bias) + zo * bias_so + zi * bias_si;
  for (uint r = 0; r < rows; ++r) {
    const float16 h16 = acc0[r] + acc1[r];
    const float8 h8 = h16.lo + h16.hi;
    const float4 h4 = h8.lo + h8.hi;
    const float2 h2 = h4.lo + h4.hi;
    float sum = h2.x + h2.y;
    for (uint k = k32; k < K; ++k) sum += A_ELEM(r, k) * Bn[k];
    float y = alpha * sum;
    if (beta != 0.0f) y += beta * R[(ulong)(m0 + r) * ldr + n];  // beta == 0 never reads R
    if (has_bias) y += bias[n];
    C[(ulong)(m0 + r) * ldc + n] = relu ? fmax(y, 0.0f) : y;
  }
}

// The k-panels of gemm's PACK_A and PACK_B, for A and B in one launch: panel p of a K x cols
// matrix (row stride ld) is its columns [p * W, p * W + W) as K x W contiguous floats from
// dst + p * K * W, zeros past the last column, with W = PANEL_A for A's a_panels panels (none
// when an NN product packs B alone) and PANEL_B for B's.
// Work-item (panel, 16-row block, z): panels [0, a_panels) are A's, the rest B's. An operand
// shared across a batch level (stride 0) is packed once, by the items with index 0 there.
#ifndef PANEL_A
#define PANEL_A 8
#endif
#ifndef PANEL_B
#define PANEL_B 16
#endif
#define PACK_PANEL(W)                                                          \
  {                                                                            \
    const uint c0 = p * (W), width = min(cols - c0, (uint)(W));                \
    __global const float* s = src + (ulong)k0 * ld + c0;                       \
    __global float* d = dst + ((ulong)p * K + k0) * (W);                       \
    for (uint k = 0; k < rows; ++k, s += ld, d += (W)) {                       \
      if (width == (W)) {                                                      \
        _Pragma("unroll") for (uint j = 0; j < (W); ++j) d[j] = s[j];          \
      } else {                                                                 \
        for (uint j = 0; j < (W); ++j) d[j] = j < width ? s[j] : 0.0f;        \
      }                                                                        \
    }                                                                          \
  }
__kernel void pack_panels(const uint K, const uint inner_count, const uint a_cols, const uint a_panels,
                          CTENSOR(float, a), const ulong lda, const ulong a_so, const ulong a_si,
                          TENSOR(float, ap), const ulong ap_so, const ulong ap_si, const uint b_cols,
                          CTENSOR(float, b), const ulong ldb, const ulong b_so, const ulong b_si,
                          TENSOR(float, bp), const ulong bp_so, const ulong bp_si) {
  const uint k0 = get_global_id(1) * 16;
  if (k0 >= K) return;
  const uint rows = min(K - k0, 16u);
  const uint z = get_global_id(2);
  const ulong zo = z / inner_count, zi = z % inner_count;
  uint p = get_global_id(0);
  if (p < a_panels) {
    if ((a_so == 0 && zo > 0) || (a_si == 0 && zi > 0)) return;
    const uint cols = a_cols;
    const ulong ld = lda;
    __global const float* src = AT(a) + zo * a_so + zi * a_si;
    __global float* dst = AT(ap) + zo * ap_so + zi * ap_si;
    PACK_PANEL(PANEL_A)
  } else {
    p -= a_panels;
    if (p * PANEL_B >= b_cols || (b_so == 0 && zo > 0) || (b_si == 0 && zi > 0)) return;
    const uint cols = b_cols;
    const ulong ld = ldb;
    __global const float* src = AT(b) + zo * b_so + zi * b_si;
    __global float* dst = AT(bp) + zo * bp_so + zi * bp_si;
    PACK_PANEL(PANEL_B)
  }
}

// dst[z][k, n] = src[z][n, k] in B's k-panels (gemm's PACK_B): src is N x K (row stride lds);
// column n of dst lies in panel n / W at dst + (n / W) * K * W + k * W + n % W, W = PANEL_B (a
// multiple of 16), and the panels are padded with zeros to whole panels. One work-item per
// 16 x 16 tile (the tiles past N write the zeros); z = outer * inner_count + inner.
__kernel void transpose(const uint N, const uint K, const uint inner_count,
                        CTENSOR(float, src), const ulong lds, const ulong s_so, const ulong s_si,
                        TENSOR(float, dst), const ulong d_so, const ulong d_si) {
  const uint k0 = get_global_id(0) * 16;
  const uint n0 = get_global_id(1) * 16;
  if (k0 >= K || n0 >= (N + PANEL_B - 1) / PANEL_B * PANEL_B) return;
  const uint z = get_global_id(2);
  const ulong zo = z / inner_count, zi = z % inner_count;
  __global const float* S = AT(src) + zo * s_so + zi * s_si;
  // The tile's 16 columns lie in one panel: row k of it starts at D + k * PANEL_B.
  __global float* D = AT(dst) + zo * d_so + zi * d_si + (ulong)(n0 / PANEL_B) * K * PANEL_B + n0 % PANEL_B;
  if (k0 + 16 <= K && n0 + 16 <= N) {
    float16 rows[16];
#pragma unroll
    for (int i = 0; i < 16; ++i) rows[i] = vload16(0, S + (ulong)(n0 + i) * lds + k0);
    float t[16][16];
#pragma unroll
    for (int i = 0; i < 16; ++i) vstore16(rows[i], 0, t[i]);
#pragma unroll
    for (int j = 0; j < 16; ++j) {
      float16 col = (float16)(t[0][j], t[1][j], t[2][j], t[3][j], t[4][j], t[5][j], t[6][j],
                              t[7][j], t[8][j], t[9][j], t[10][j], t[11][j], t[12][j], t[13][j],
                              t[14][j], t[15][j]);
      vstore16(col, 0, D + (ulong)(k0 + j) * PANEL_B);
    }
    return;
  }
  for (uint j = k0; j < min(k0 + 16, K); ++j)
    for (uint i = 0; i < 16; ++i)
      D[(ulong)j * PANEL_B + i] = n0 + i < N ? S[(ulong)(n0 + i) * lds + j] : 0.0f;
}

// Column sums in a fixed order: y[p, col] = beta * y[p, col] + sum of x[r, col] (times w[r, col]
// when with_w) over rows r in [p*chunk, min(rows, (p+1)*chunk)), summed sequentially.
// Work-item (x, p): 16 columns. Run twice (partials over row chunks, then the sum of the
// partials) it is the deterministic bias gradient (and with w a per-column gain's gradient);
// the result depends only on the shapes, never on the device or thread count.
__kernel void column_sums(const uint rows, const uint cols, const uint chunk,
                          CTENSOR(float, x), const ulong ldx, const uint with_w, CTENSOR(float, w),
                          const float beta, TENSOR(float, y), const ulong ldy) {
  const uint c0 = get_global_id(0) * 16;
  const uint p = get_global_id(1);
  const uint begin = p * chunk;
  if (c0 >= cols || begin >= rows) return;
  const uint end = min(rows, begin + chunk);
  __global const float* X = AT(x) + c0;
  __global const float* W = AT(w) + c0;
  __global float* Y = AT(y) + (ulong)p * ldy + c0;
  if (c0 + 16 <= cols) {
    float16 acc = (float16)(0.0f);
    if (with_w)
      for (uint r = begin; r < end; ++r) acc += vload16(0, X + (ulong)r * ldx) * vload16(0, W + (ulong)r * ldx);
    else
      for (uint r = begin; r < end; ++r) acc += vload16(0, X + (ulong)r * ldx);
    if (beta != 0.0f) acc += beta * vload16(0, Y);
    vstore16(acc, 0, Y);
    return;
  }
  for (uint j = 0; j < cols - c0; ++j) {
    float acc = 0.0f;
    for (uint r = begin; r < end; ++r) acc += X[(ulong)r * ldx + j] * (with_w ? W[(ulong)r * ldx + j] : 1.0f);
    Y[j] = beta != 0.0f ? acc + beta * Y[j] : acc;
  }
}
