// Fused multi-head scaled-dot-product attention: forward (online softmax, stores the per-row
// logsumexp) and backward (dq per query tile, dk/dv per key tile, no atomics). Layout and math
// in docs/attention.md; launchers in core/attention.cpp.
//
// q [B, Tq, H*DH], k and v [B, Tk, H*DH], o [B, Tq, H*DH]: heads interleaved in the last
// dimension, so head h of row t is the DH values at t*H*DH + h*DH. lse and delta are [B, H, Tq].
// The forward kernels take q's sentence stride q_bs (Tq*H*DH when contiguous): a decoding step's
// queries sit in rows of a slab that the step's key and value GEMM also writes.
// Scores s = scale * (q . k). Masks: causal (query t sees keys 0..q_offset+t), key lengths
// (keys >= klen[b] hidden), query lengths (rows >= qlen[b] give 0 and get no gradient). A row
// that sees no key gives 0.
// Dropout on the attention weights: element (row r = (b*H+h)*Tq+t, key j) is kept when
// momp_uniform(component j%4 of momp_random4(seed, step, op, r*(Tk4/4) + j/4)) > p_drop, with
// Tk4 = Tk rounded up to 4, and kept weights are scaled by keep_scale = 1/(1-p_drop).
//
// CPU-shaped for PoCL (no __local memory, no barriers, unrolled inner loops, every reduction in
// a fixed order: the same input gives the same bits). Two layouts:
//  - tiles (attention_forward, attention_backward_dq, attention_backward_dkdv): a work-item
//    owns 16 query rows (16 keys for dk/dv) in the lanes of float16 vectors; a dot product is
//    DH FMAs of a lane vector with a broadcast scalar, so scores arrive as vectors (no
//    horizontal sums) and exp() and the dropout Philox run 16 wide. The tile's transposed
//    rows and accumulators live in private arrays (4 * DH * 16 floats at most).
//  - rows (attention_forward_rows): one work-item per query row, vectorised over the head
//    with horizontal sums per key; for few query rows (KV-cache decoding), where 16-row tiles
//    would leave most lanes idle.
// Tunables (-D, set by core/attention.cpp):
//   DH       head size (required)
//   HEADS    number of heads H (required; a constant row stride H*DH keeps the key rows of a
//            block at fixed offsets from one pointer instead of a register each)
//   KB       keys per block of the online softmax (tile and rows forward), 4, 8 or 16
//            (default 8: 16 rows at a 4 KB stride would share one 12-way L1 set)
//   KBQ      keys per block of the dq kernel, a multiple of 4 (default 4: its k and v rows are
//            live together, 2*KBQ rows at the row stride, which is 4 KB for 16 heads of 64)
//   QB       queries per step of the dk/dv kernel, 4 or 8 (default 4)
//   VW       rows kernel: vector width over the head, 1, 2, 4, 8 or 16, dividing DH (default 4)
//   DROPOUT  0: no dropout code at all; 1: dropout with p_drop, keep_scale and the RNG key
//   ALWAYS_INLINE, NOINLINE  function attributes (GNU syntax by default; a compiler without
//            them can define both as `inline`)
#include "common.h"
#include "philox.h"

#ifndef DH
#error "attention.cl needs -D DH=<head size>"
#endif
#ifndef HEADS
#error "attention.cl needs -D HEADS=<number of heads>"
#endif
#ifndef KB
#define KB 8
#endif
#ifndef KBQ
#define KBQ 4
#endif
#ifndef QB
#define QB 4
#endif
#ifndef VW
#define VW 4
#endif
#ifndef DROPOUT
#define DROPOUT 0
#endif
#if DH % VW != 0
#error "VW must divide DH"
#endif
#if KB % 4 != 0 || KBQ % 4 != 0 || QB % 4 != 0
#error "KB, KBQ and QB must be multiples of 4"
#endif

#define LANES 16  // rows (or keys) per tile: one float16
// Block functions are called with a constant `last` for full blocks; inlining is what turns
// their row offsets into constants (PoCL does not inline them on its own).
#ifndef ALWAYS_INLINE
#define ALWAYS_INLINE inline __attribute__((always_inline))
#endif
#ifndef NOINLINE
// Tail blocks: one more inlined copy of a block would only cost compile time.
#define NOINLINE __attribute__((noinline))
#endif
#define IOTA16 ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define UIOTA16 ((uint16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))

// Fixed-order horizontal sums and maxima (pairwise halves).
inline float hsum2(const float2 x) { return x.x + x.y; }
inline float hsum4(const float4 x) { return hsum2(x.lo + x.hi); }
inline float hsum8(const float8 x) { return hsum4(x.lo + x.hi); }
inline float hsum16(const float16 x) { return hsum8(x.lo + x.hi); }
inline float hmax4(const float4 x) {
  const float2 y = fmax(x.lo, x.hi);
  return fmax(y.x, y.y);
}
inline float hmax8(const float8 x) { return hmax4(fmax(x.lo, x.hi)); }
inline float hmax16(const float16 x) { return hmax8(fmax(x.lo, x.hi)); }

// Keys [0, n) of batch b not hidden by the key-length mask.
inline uint key_limit(const uint Tk, const int use_klen, __global const int* klen, const uint b) {
  return use_klen ? min(Tk, (uint)max(klen[b], 0)) : Tk;
}

// Query rows [0, n) of batch b that are real (the rest are padding).
inline uint query_limit(const uint Tq, const int use_qlen, __global const int* qlen, const uint b) {
  return use_qlen ? min(Tq, (uint)max(qlen[b], 0)) : Tq;
}

// Keys [0, n) that query row t of batch b sees: 0 for a padded row or t >= Tq.
inline uint visible_keys(const uint t, const uint b, const uint Tq, const uint Tk,
                         const uint q_offset, const int causal, const int use_klen,
                         __global const int* klen, const int use_qlen, __global const int* qlen) {
  if (t >= query_limit(Tq, use_qlen, qlen, b)) return 0;
  uint n = key_limit(Tk, use_klen, klen, b);
  if (causal) n = min(n, q_offset + t + 1);
  return n;
}

// Every lane with mask (< 0 in an int16 comparison result) set gets x, the others -inf.
inline float16 keep_or_ninf(const float16 x, const int16 mask) {
  return select((float16)(-INFINITY), x, mask);
}

#if DROPOUT
// momp_random4 (kernels/philox.h) for 16 counters at once, turned into dropout factors:
// lane L of f[c] is 0 or keep_scale for component c (x, y, z, w) of block blocks[L], kept when
// momp_uniform(bits) > p_drop. The same rounds and the same exact float math as philox.h.
inline void dropout16(const uint16 blocks, const uint op, const ulong step, const ulong seed,
                      const float p_drop, const float keep_scale, float16* f) {
  const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  uint16 c0 = blocks, c1 = (uint16)(op), c2 = (uint16)((uint)step);
  uint16 c3 = (uint16)((uint)(step >> 32));
  uint k0 = (uint)seed, k1 = (uint)(seed >> 32);
  for (int r = 0; r < 10; ++r) {
    const uint16 hi0 = mul_hi((uint16)(M0), c0), lo0 = (uint16)(M0) * c0;
    const uint16 hi1 = mul_hi((uint16)(M1), c2), lo1 = (uint16)(M1) * c2;
    c0 = hi1 ^ c1 ^ (uint16)(k0);
    c1 = lo1;
    c2 = hi0 ^ c3 ^ (uint16)(k1);
    c3 = lo0;
    k0 += W0;
    k1 += W1;
  }
  const uint16 comps[4] = {c0, c1, c2, c3};
#pragma unroll
  for (int c = 0; c < 4; ++c) {
    const float16 u = (convert_float16(comps[c] >> 8) + 1.0f) * (1.0f / 16777216.0f);
    f[c] = select((float16)(0.0f), (float16)(keep_scale), u > (float16)(p_drop));
  }
}
#endif

// ---- tiles: 16 rows in the lanes of float16 vectors ----

// In-place transpose of a 16 x 16 block held as 16 float16 rows: four stages that swap the
// off-diagonal h x h blocks (h = 8, 4, 2, 1) with constant swizzles.
inline void transpose16(float16* r) {
#pragma unroll
  for (int i = 0; i < 8; ++i) {
    const float16 x = r[i], y = r[i + 8];
    r[i] = (float16)(x.lo, y.lo);
    r[i + 8] = (float16)(x.hi, y.hi);
  }
#pragma unroll
  for (int i = 0; i < 16; ++i) {
    if (i & 4) continue;
    const float16 x = r[i], y = r[i + 4];
    r[i] = (float16)(x.s0123, y.s0123, x.s89ab, y.s89ab);
    r[i + 4] = (float16)(x.s4567, y.s4567, x.scdef, y.scdef);
  }
#pragma unroll
  for (int i = 0; i < 16; ++i) {
    if (i & 2) continue;
    const float16 x = r[i], y = r[i + 2];
    r[i] = (float16)(x.s01, y.s01, x.s45, y.s45, x.s89, y.s89, x.scd, y.scd);
    r[i + 2] = (float16)(x.s23, y.s23, x.s67, y.s67, x.sab, y.sab, x.sef, y.sef);
  }
#pragma unroll
  for (int i = 0; i < 16; i += 2) {
    const float16 x = r[i], y = r[i + 1];
    r[i] = (float16)(x.s0, y.s0, x.s2, y.s2, x.s4, y.s4, x.s6, y.s6, x.s8, y.s8, x.sa, y.sa,
                     x.sc, y.sc, x.se, y.se);
    r[i + 1] = (float16)(x.s1, y.s1, x.s3, y.s3, x.s5, y.s5, x.s7, y.s7, x.s9, y.s9, x.sb, y.sb,
                         x.sd, y.sd, x.sf, y.sf);
  }
}

// t[d] (lane L) = rows[L][d]: the DH x 16 transpose of 16 rows of DH floats.
inline void load_transposed(__global const float* const* rows, float16* t) {
#if DH % 16 == 0
  for (uint d0 = 0; d0 < DH; d0 += 16) {
    float16 r[16];
#pragma unroll
    for (int L = 0; L < 16; ++L) r[L] = vload16(0, rows[L] + d0);
    transpose16(r);
#pragma unroll
    for (int i = 0; i < 16; ++i) t[d0 + i] = r[i];
  }
#else
  for (uint d = 0; d < DH; ++d) {
    float x[16];
#pragma unroll
    for (int L = 0; L < 16; ++L) x[L] = rows[L][d];
    t[d] = vload16(0, x);
  }
#endif
}

// rows[L][d] = mul[L] * t[d] (lane L) + beta * rows[L][d] for the lanes L < n (beta 0 never
// reads the rows).
inline void store_transposed(const float16* t, const float16 mul, const float beta,
                             __global float* const* rows, const uint n) {
#if DH % 16 == 0
  for (uint d0 = 0; d0 < DH; d0 += 16) {
    float16 r[16];
#pragma unroll
    for (int i = 0; i < 16; ++i) r[i] = t[d0 + i] * mul;
    transpose16(r);
#pragma unroll
    for (int L = 0; L < 16; ++L) {
      if ((uint)L < n) {
        __global float* dst = rows[L] + d0;
        vstore16(beta == 0.0f ? r[L] : fma((float16)(beta), vload16(0, dst), r[L]), 0, dst);
      }
    }
  }
#else
  float m[16];
  vstore16(mul, 0, m);
  for (uint d = 0; d < DH; ++d) {
    float x[16];
    vstore16(t[d], 0, x);
#pragma unroll
    for (int L = 0; L < 16; ++L) {
      if ((uint)L < n) {
        const float g = m[L] * x[L];
        rows[L][d] = beta == 0.0f ? g : fma(beta, rows[L][d], g);
      }
    }
  }
#endif
}

// ---- forward, tiles of 16 query rows ----

#define LD ((ulong)HEADS * DH)  // row stride of q, k, v, o: a constant, so rows are offsets

// One block of KB keys j0 .. j0+KB-1 for a forward tile: the keys' rows are k0 + r * LD with
// r = min(jj, last) (last = KB - 1 for a full block: constant offsets from one pointer; the
// tail block re-reads its last visible key, then masks it).
ALWAYS_INLINE void forward_block(const float16* qt, float16* acc, float16* m, float16* l,
                                 const int16 kend, const uint j0, const uint last,
                                 __global const float* k0, __global const float* v0,
                                 const float scale, const uint16 drop_rows, const uint per_row,
                                 const uint op, const ulong step, const ulong seed,
                                 const float p_drop, const float keep_scale) {
  float16 s[KB];
#pragma unroll
  for (int jj = 0; jj < KB; ++jj) s[jj] = (float16)(0.0f);
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    const float16 qd = qt[d];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj)
      s[jj] = fma(qd, (float16)(k0[(ulong)min((uint)jj, last) * LD + d]), s[jj]);
  }
  float16 mb = *m;
#pragma unroll
  for (int jj = 0; jj < KB; ++jj) {
    s[jj] = keep_or_ninf(s[jj] * scale, (int16)((int)(j0 + jj)) < kend);
    mb = fmax(mb, s[jj]);
  }
  // A lane that has seen no key yet keeps m = -inf: shift by 0 there (exp(-inf) = 0).
  const float16 shift = select(mb, (float16)(0.0f), mb == (float16)(-INFINITY));
  const float16 alpha = exp(*m - shift);
  float16 p[KB];
  float16 psum = (float16)(0.0f);
#pragma unroll
  for (int jj = 0; jj < KB; ++jj) {
    p[jj] = exp(s[jj] - shift);
    psum += p[jj];
  }
  *l = *l * alpha + psum;
  *m = mb;
#if DROPOUT
#pragma unroll
  for (int g = 0; g < KB / 4; ++g) {
    float16 f[4];
    dropout16(drop_rows * per_row + (j0 / 4 + g), op, step, seed, p_drop, keep_scale, f);
#pragma unroll
    for (int c = 0; c < 4; ++c) p[4 * g + c] *= f[c];
  }
#endif
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    float16 a = acc[d] * alpha;
#pragma unroll
    for (int jj = 0; jj < KB; ++jj)
      a = fma(p[jj], (float16)(v0[(ulong)min((uint)jj, last) * LD + d]), a);
    acc[d] = a;
  }
}

// The tail block: a separate function, so that only the full blocks are inlined.
NOINLINE void forward_block_tail(const float16* qt, float16* acc, float16* m, float16* l,
                                 const int16 kend, const uint j0, const uint last,
                                 __global const float* k0, __global const float* v0,
                                 const float scale, const uint16 drop_rows, const uint per_row,
                                 const uint op, const ulong step, const ulong seed,
                                 const float p_drop, const float keep_scale) {
  forward_block(qt, acc, m, l, kend, j0, last, k0, v0, scale, drop_rows, per_row, op, step, seed,
                p_drop, keep_scale);
}

// Work-item (b, h, rows t0 .. t0+15): keys in blocks of KB; per key, a float16 of the 16 rows'
// scores; online softmax per lane. o = sum_j softmax_j * drop_j * v_j; lse[r] = max +
// log(sum) of the scores (0 for a row that sees no key; never read). store_lse 0: lse is not
// written (inference).
__kernel void attention_forward(
    const uint B, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), const ulong q_bs,
    CTENSOR(float, k), CTENSOR(float, v), TENSOR(float, o), const int store_lse,
    TENSOR(float, lse)) {
  const uint tiles = (Tq + LANES - 1) / LANES;
  const uint gid = get_global_id(0);
  if (gid >= B * HEADS * tiles) return;
  const uint t0 = (gid % tiles) * LANES, bh = gid / tiles, h = bh % HEADS, b = bh / HEADS;
  const ulong ld = (ulong)HEADS * DH;  // a constant: rows are fixed offsets of one pointer
  __global const float* qbase = AT(q) + (ulong)b * q_bs + h * DH;
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;

  int kend_a[LANES];
  uint kmax = 0;
  __global const float* qrows[LANES];
#pragma unroll
  for (int lane = 0; lane < LANES; ++lane) {
    const uint n = visible_keys(t0 + lane, b, Tq, Tk, q_offset, causal, use_klen, AT(klen),
                                use_qlen, AT(qlen));
    kend_a[lane] = (int)n;
    kmax = max(kmax, n);
    qrows[lane] = qbase + (ulong)min(t0 + lane, Tq - 1) * ld;  // rows past Tq: never stored
  }
  float16 qt[DH], acc[DH];  // q^T of the tile, output accumulators (lane = row)
  load_transposed(qrows, qt);
  for (uint d = 0; d < DH; ++d) acc[d] = (float16)(0.0f);
  const int16 kend = vload16(0, kend_a);
  float16 m = (float16)(-INFINITY), l = (float16)(0.0f);
  const uint16 drop_rows = (uint16)(bh * Tq + t0) + UIOTA16;  // dropout counters per lane
  const uint per_row = (Tk + 3) / 4;
  uint j0 = 0;
  for (; j0 + KB <= kmax; j0 += KB)
    forward_block(qt, acc, &m, &l, kend, j0, KB - 1, kbase + j0 * ld, vbase + j0 * ld, scale,
                  drop_rows, per_row, op, step, seed, p_drop, keep_scale);
  if (j0 < kmax)
    forward_block_tail(qt, acc, &m, &l, kend, j0, kmax - 1 - j0, kbase + j0 * ld,
                       vbase + j0 * ld, scale, drop_rows, per_row, op, step, seed, p_drop,
                       keep_scale);
  __global float* orows[LANES];
#pragma unroll
  for (int lane = 0; lane < LANES; ++lane)
    orows[lane] = AT(o) + ((ulong)b * Tq + min(t0 + lane, Tq - 1)) * ld + h * DH;
  store_transposed(acc, select(1.0f / l, (float16)(0.0f), kend == 0), 0.0f, orows, Tq - t0);
  if (store_lse) {
    float lsev[LANES];
    vstore16(select(m + log(l), (float16)(0.0f), kend == 0), 0, lsev);
#pragma unroll
    for (int lane = 0; lane < LANES; ++lane)
      if (t0 + lane < Tq) AT(lse)[bh * Tq + t0 + lane] = lsev[lane];
  }
}

// ---- forward, one query row per work-item (few rows: KV-cache decoding) ----

#if VW == 16
#define floatv float16
#define VLOAD(p) vload16(0, p)
#define VSTORE(x, p) vstore16(x, 0, p)
#define HSUMV hsum16
#elif VW == 8
#define floatv float8
#define VLOAD(p) vload8(0, p)
#define VSTORE(x, p) vstore8(x, 0, p)
#define HSUMV hsum8
#elif VW == 4
#define floatv float4
#define VLOAD(p) vload4(0, p)
#define VSTORE(x, p) vstore4(x, 0, p)
#define HSUMV hsum4
#elif VW == 2
#define floatv float2
#define VLOAD(p) vload2(0, p)
#define VSTORE(x, p) vstore2(x, 0, p)
#define HSUMV hsum2
#elif VW == 1
#define floatv float
#define VLOAD(p) (*(p))
#define VSTORE(x, p) (*(p) = (x))
#define HSUMV(x) (x)
#else
#error "VW must be 1, 2, 4, 8 or 16"
#endif
#define NC (DH / VW)

// A block of KB keys as one vector.
#if KB == 4
#define floatkb float4
#define intkb int4
#define VLOADKB(p) vload4(0, p)
#define VSTOREKB(x, p) vstore4(x, 0, p)
#define HSUMKB hsum4
#define HMAXKB hmax4
#define IOTAKB ((int4)(0, 1, 2, 3))
#elif KB == 8
#define floatkb float8
#define intkb int8
#define VLOADKB(p) vload8(0, p)
#define VSTOREKB(x, p) vstore8(x, 0, p)
#define HSUMKB hsum8
#define HMAXKB hmax8
#define IOTAKB ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#elif KB == 16
#define floatkb float16
#define intkb int16
#define VLOADKB(p) vload16(0, p)
#define VSTOREKB(x, p) vstore16(x, 0, p)
#define HSUMKB hsum16
#define HMAXKB hmax16
#define IOTAKB IOTA16
#else
#error "KB must be 4, 8 or 16"
#endif

// One work-item per row r = (b*H + h)*Tq + t, vectorised over the head: a block's KB scores
// (horizontal sums) as one vector, masked after summing (a per-key branch would let the
// compiler serialise each dot product's FMA chain), one rescale, then the weighted values.
// Same outputs as attention_forward up to float rounding (the sums run in another order).
__kernel void attention_forward_rows(
    const uint B, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), const ulong q_bs,
    CTENSOR(float, k), CTENSOR(float, v), TENSOR(float, o), const int store_lse,
    TENSOR(float, lse)) {
  const uint r = get_global_id(0);
  if (r >= B * HEADS * Tq) return;
  const uint t = r % Tq, bh = r / Tq, h = bh % HEADS, b = bh / HEADS;
  const ulong ld = (ulong)HEADS * DH;  // a constant: rows are fixed offsets of one pointer
  const uint kend = visible_keys(t, b, Tq, Tk, q_offset, causal, use_klen, AT(klen), use_qlen,
                                 AT(qlen));
  __global const float* qrow = AT(q) + (ulong)b * q_bs + (ulong)t * ld + h * DH;
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;
  __global float* orow = AT(o) + ((ulong)b * Tq + t) * ld + h * DH;

  floatv qv[NC], acc[NC];
#pragma unroll
  for (int c = 0; c < NC; ++c) {
    qv[c] = VLOAD(qrow + c * VW);
    acc[c] = (floatv)(0.0f);
  }
  float m = -INFINITY, l = 0.0f;
#if DROPOUT
  float fdrop[64];  // dropout factors of keys [j0 - j0 % 64, + 64)
#endif
  for (uint j0 = 0; j0 < kend; j0 += KB) {
    __global const float* kr[KB];
    __global const float* vr[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      const ulong row = min(j0 + jj, kend - 1);
      kr[jj] = kbase + row * ld;
      vr[jj] = vbase + row * ld;
    }
    floatv sacc[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) sacc[jj] = (floatv)(0.0f);
#pragma unroll
    for (int c = 0; c < NC; ++c)
#pragma unroll
      for (int jj = 0; jj < KB; ++jj) sacc[jj] = fma(qv[c], VLOAD(kr[jj] + c * VW), sacc[jj]);
    float sa[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) sa[jj] = HSUMV(sacc[jj]) * scale;
    const floatkb s = select((floatkb)(-INFINITY), VLOADKB(sa), IOTAKB < (intkb)((int)(kend - j0)));
    const float mb = fmax(m, HMAXKB(s));  // finite: key j0 is visible
    const float alpha = exp(m - mb);      // 0 on the first block (m = -inf)
    floatkb p = exp(s - mb);
    l = l * alpha + HSUMKB(p);
    m = mb;
#if DROPOUT
    if (j0 % 64 == 0) {
      // Blocks r*Tk4/4 + j0/4 + L, L < 16: lane L of component c is key j0 + 4L + c.
      float16 f[4];
      dropout16((uint16)(r * ((Tk + 3) / 4) + j0 / 4) + UIOTA16, op, step, seed, p_drop,
                keep_scale, f);
#pragma unroll
      for (int c = 0; c < 4; ++c) {
        float lanes[16];
        vstore16(f[c], 0, lanes);
#pragma unroll
        for (int L = 0; L < 16; ++L) fdrop[4 * L + c] = lanes[L];
      }
    }
    p *= VLOADKB(fdrop + j0 % 64);
#endif
    float pa[KB];
    VSTOREKB(p, pa);
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      floatv a = acc[c] * alpha;
#pragma unroll
      for (int jj = 0; jj < KB; ++jj) a = fma((floatv)(pa[jj]), VLOAD(vr[jj] + c * VW), a);
      acc[c] = a;
    }
  }
  const float inv = kend > 0 ? 1.0f / l : 0.0f;
#pragma unroll
  for (int c = 0; c < NC; ++c) VSTORE(acc[c] * inv, orow + c * VW);
  if (store_lse) AT(lse)[r] = kend > 0 ? m + log(l) : 0.0f;
}

// ---- backward ----

// One block of KBQ keys j0 .. j0+KBQ-1 for a dq tile (rows as in forward_block): adds
// sum_j dS_j k_j to the dq sums gt.
ALWAYS_INLINE void dq_block(const float16* qt, const float16* dt, float16* gt, const int16 kend,
                            const float16 Lv, const float16 Dv, const uint j0, const uint last,
                            __global const float* k0, __global const float* v0,
                            const float scale, const uint16 drop_rows, const uint per_row,
                            const uint op, const ulong step, const ulong seed,
                            const float p_drop, const float keep_scale) {
  float16 s[KBQ], a[KBQ];
#pragma unroll
  for (int jj = 0; jj < KBQ; ++jj) s[jj] = a[jj] = (float16)(0.0f);
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    const float16 qd = qt[d], dd = dt[d];
#pragma unroll
    for (int jj = 0; jj < KBQ; ++jj) {
      const ulong off = (ulong)min((uint)jj, last) * LD + d;
      s[jj] = fma(qd, (float16)(k0[off]), s[jj]);
      a[jj] = fma(dd, (float16)(v0[off]), a[jj]);
    }
  }
#if DROPOUT
#pragma unroll
  for (int g = 0; g < KBQ / 4; ++g) {
    float16 f[4];
    dropout16(drop_rows * per_row + (j0 / 4 + g), op, step, seed, p_drop, keep_scale, f);
#pragma unroll
    for (int c = 0; c < 4; ++c) a[4 * g + c] *= f[c];
  }
#endif
  float16 ds[KBQ];
#pragma unroll
  for (int jj = 0; jj < KBQ; ++jj) {
    const float16 p = exp(keep_or_ninf(s[jj] * scale, (int16)((int)(j0 + jj)) < kend) - Lv);
    ds[jj] = p * (a[jj] - Dv);
  }
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    float16 g = gt[d];
#pragma unroll
    for (int jj = 0; jj < KBQ; ++jj)
      g = fma(ds[jj], (float16)(k0[(ulong)min((uint)jj, last) * LD + d]), g);
    gt[d] = g;
  }
}

// The tail block: a separate function, so that only the full blocks are inlined.
NOINLINE void dq_block_tail(const float16* qt, const float16* dt, float16* gt, const int16 kend,
                            const float16 Lv, const float16 Dv, const uint j0, const uint last,
                            __global const float* k0, __global const float* v0,
                            const float scale, const uint16 drop_rows, const uint per_row,
                            const uint op, const ulong step, const ulong seed,
                            const float p_drop, const float keep_scale) {
  dq_block(qt, dt, gt, kend, Lv, Dv, j0, last, k0, v0, scale, drop_rows, per_row, op, step,
           seed, p_drop, keep_scale);
}

// Part 1, work-item (b, h, query rows t0 .. t0+15) in lanes: delta = do . o per row (the row
// sum of P * dP that the softmax backward needs), then dq = scale * sum_j dS_j k_j with
// dS_j = P_j (drop_j dA_j - delta), P_j = exp(s_j - lse), dA_j = do . v_j. dq = beta * dq +
// that (beta 0 never reads dq); want_dq 0 only writes delta. Rows that see no key get
// delta 0 and dq = beta * dq.
__kernel void attention_backward_dq(
    const uint B, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), CTENSOR(float, k),
    CTENSOR(float, v), CTENSOR(float, o), CTENSOR(float, dout), CTENSOR(float, lse),
    TENSOR(float, delta), const int want_dq, const float beta, TENSOR(float, dq)) {
  const uint tiles = (Tq + LANES - 1) / LANES;
  const uint gid = get_global_id(0);
  if (gid >= B * HEADS * tiles) return;
  const uint t0 = (gid % tiles) * LANES, bh = gid / tiles, h = bh % HEADS, b = bh / HEADS;
  const ulong ld = (ulong)HEADS * DH;  // a constant: rows are fixed offsets of one pointer
  const ulong head_off = (ulong)b * Tq * ld + h * DH;
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;

  int kend_a[LANES];
  float L_a[LANES];
  uint kmax = 0;
#pragma unroll
  for (int lane = 0; lane < LANES; ++lane) {
    const uint t = t0 + lane;
    const uint n = visible_keys(t, b, Tq, Tk, q_offset, causal, use_klen, AT(klen), use_qlen,
                                AT(qlen));
    kend_a[lane] = (int)n;
    kmax = max(kmax, n);
    L_a[lane] = AT(lse)[bh * Tq + min(t, Tq - 1)];
  }
  const int16 kend = vload16(0, kend_a);
  const float16 Lv = vload16(0, L_a);
  // q^T, do^T and the dq sums of the tile (lane = row; rows past Tq are never stored).
  float16 qt[DH], dt[DH], gt[DH];
  {
    __global const float* orows[LANES];
    __global const float* drows[LANES];
    __global const float* qrows[LANES];
#pragma unroll
    for (int lane = 0; lane < LANES; ++lane) {
      const ulong off = head_off + (ulong)min(t0 + lane, Tq - 1) * ld;
      orows[lane] = AT(o) + off;
      drows[lane] = AT(dout) + off;
      qrows[lane] = AT(q) + off;
    }
    load_transposed(orows, gt);  // o^T, for delta
    load_transposed(drows, dt);
    load_transposed(qrows, qt);
  }
  float16 Dv = (float16)(0.0f);
  for (uint d = 0; d < DH; ++d) {
    Dv = fma(dt[d], gt[d], Dv);
    gt[d] = (float16)(0.0f);
  }
  Dv = select(Dv, (float16)(0.0f), kend == 0);
  {
    float D_a[LANES];
    vstore16(Dv, 0, D_a);
#pragma unroll
    for (int lane = 0; lane < LANES; ++lane)
      if (t0 + lane < Tq) AT(delta)[bh * Tq + t0 + lane] = D_a[lane];
  }
  if (!want_dq) return;
  const uint16 drop_rows = (uint16)(bh * Tq + t0) + UIOTA16;
  const uint per_row = (Tk + 3) / 4;
  uint j0 = 0;
  for (; j0 + KBQ <= kmax; j0 += KBQ)
    dq_block(qt, dt, gt, kend, Lv, Dv, j0, KBQ - 1, kbase + j0 * ld, vbase + j0 * ld, scale,
             drop_rows, per_row, op, step, seed, p_drop, keep_scale);
  if (j0 < kmax)
    dq_block_tail(qt, dt, gt, kend, Lv, Dv, j0, kmax - 1 - j0, kbase + j0 * ld, vbase + j0 * ld,
                  scale, drop_rows, per_row, op, step, seed, p_drop, keep_scale);
  __global float* dqrows[LANES];
#pragma unroll
  for (int lane = 0; lane < LANES; ++lane)
    dqrows[lane] = AT(dq) + head_off + (ulong)min(t0 + lane, Tq - 1) * ld;
  store_transposed(gt, (float16)(scale), beta, dqrows, Tq - t0);
}

// One step of QB queries i0 .. i0+QB-1 for a dk/dv tile: the queries' rows are q0 + r * LD
// (and d0 + r * LD for dout) with r = min(ii, last), as in forward_block; a row past the last
// real query is re-read and masked. Adds the queries' terms to the dk and dv sums gk, gv.
ALWAYS_INLINE void dkdv_block(const float16* kt, const float16* vt, float16* gk, float16* gv,
                              const int16 key, const int16 key_ok, const uint i0,
                              const uint last, const uint qend, const int causal,
                              const uint q_offset, __global const float* q0,
                              __global const float* d0, __global const float* lse0,
                              __global const float* delta0, const float scale, const uint row0,
                              const uint per_row, const uint kblock0, const uint op,
                              const ulong step, const ulong seed, const float p_drop,
                              const float keep_scale) {
  float L[QB], D[QB];
#pragma unroll
  for (int ii = 0; ii < QB; ++ii) {
    L[ii] = lse0[min((uint)ii, last)];
    D[ii] = delta0[min((uint)ii, last)];
  }
  float16 s[QB], a[QB];
#pragma unroll
  for (int ii = 0; ii < QB; ++ii) s[ii] = a[ii] = (float16)(0.0f);
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    const float16 kd = kt[d], vd = vt[d];
#pragma unroll
    for (int ii = 0; ii < QB; ++ii) {
      const ulong off = (ulong)min((uint)ii, last) * LD + d;
      s[ii] = fma(kd, (float16)(q0[off]), s[ii]);
      a[ii] = fma(vd, (float16)(d0[off]), a[ii]);
    }
  }
#if DROPOUT
  float16 fq[QB];  // dropout factors of each query's 16 keys
  {
    // 4 queries per call: lane 4*ii + g is query i0 + ii's Philox block of keys j0 + 4g ..
    // j0 + 4g + 3 (block kblock0 + g of its row), whose components c give key lane 4g + c.
    const uint16 qsel = convert_uint16(IOTA16 >> 2), kblk = convert_uint16(IOTA16 & 3);
#pragma unroll
    for (int g4 = 0; g4 < QB / 4; ++g4) {
      float16 f[4];
      dropout16((row0 + 4 * g4 + qsel) * per_row + kblock0 + kblk, op, step, seed, p_drop,
                keep_scale, f);
      float fc[4][16];
#pragma unroll
      for (int c = 0; c < 4; ++c) vstore16(f[c], 0, fc[c]);
#pragma unroll
      for (int ii = 0; ii < 4; ++ii) {
        float fk[16];
#pragma unroll
        for (int g = 0; g < 4; ++g)
#pragma unroll
          for (int c = 0; c < 4; ++c) fk[4 * g + c] = fc[c][4 * ii + g];
        fq[4 * g4 + ii] = vload16(0, fk);
      }
    }
  }
#endif
  float16 pa[QB], dsv[QB];
#pragma unroll
  for (int ii = 0; ii < QB; ++ii) {
    const uint i = i0 + ii;
    int16 vis = key_ok & (int16)(i < qend ? -1 : 0);
    if (causal) vis &= key <= (int16)((int)(q_offset + i));
    const float16 p = exp(keep_or_ninf(s[ii] * scale, vis) - L[ii]);
#if DROPOUT
    pa[ii] = p * fq[ii];
    dsv[ii] = p * (a[ii] * fq[ii] - D[ii]);
#else
    pa[ii] = p;
    dsv[ii] = p * (a[ii] - D[ii]);
#endif
  }
#pragma unroll 4
  for (uint d = 0; d < DH; ++d) {
    float16 x = gv[d], y = gk[d];
#pragma unroll
    for (int ii = 0; ii < QB; ++ii) {
      const ulong off = (ulong)min((uint)ii, last) * LD + d;
      x = fma(pa[ii], (float16)(d0[off]), x);
      y = fma(dsv[ii], (float16)(q0[off]), y);
    }
    gv[d] = x;
    gk[d] = y;
  }
}

// The tail block: a separate function, so that only the full blocks are inlined.
NOINLINE void dkdv_block_tail(const float16* kt, const float16* vt, float16* gk, float16* gv,
                              const int16 key, const int16 key_ok, const uint i0,
                              const uint last, const uint qend, const int causal,
                              const uint q_offset, __global const float* q0,
                              __global const float* d0, __global const float* lse0,
                              __global const float* delta0, const float scale, const uint row0,
                              const uint per_row, const uint kblock0, const uint op,
                              const ulong step, const ulong seed, const float p_drop,
                              const float keep_scale) {
  dkdv_block(kt, vt, gk, gv, key, key_ok, i0, last, qend, causal, q_offset, q0, d0, lse0, delta0,
             scale, row0, per_row, kblock0, op, step, seed, p_drop, keep_scale);
}

// Part 2, work-item (b, h, keys j0 .. j0+15) in lanes, looping over the queries that see them
// in increasing order, QB at a time: dv_j = sum_i drop_ij P_ij do_i and dk_j = scale *
// sum_i dS_ij q_i, with P_ij = exp(s_ij - lse_i) and dS_ij = P_ij (drop_ij do_i . v_j -
// delta_i). Hidden keys get zero gradient. dk = beta_k * dk + .., dv = beta_v * dv + .. (beta 0
// never reads); want_dk / want_dv 0 skip that store.
__kernel void attention_backward_dkdv(
    const uint B, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), CTENSOR(float, k),
    CTENSOR(float, v), CTENSOR(float, dout), CTENSOR(float, lse), CTENSOR(float, delta),
    const int want_dk, const float beta_k, TENSOR(float, dk), const int want_dv,
    const float beta_v, TENSOR(float, dv)) {
  const uint tiles = (Tk + LANES - 1) / LANES;
  const uint gid = get_global_id(0);
  if (gid >= B * HEADS * tiles) return;
  const uint j0 = (gid % tiles) * LANES, bh = gid / tiles, h = bh % HEADS, b = bh / HEADS;
  const ulong ld = (ulong)HEADS * DH;  // a constant: rows are fixed offsets of one pointer
  const uint klim = key_limit(Tk, use_klen, AT(klen), b);
  const uint qend = klim > j0 ? query_limit(Tq, use_qlen, AT(qlen), b) : 0;
  const uint qbegin = causal && j0 > q_offset ? j0 - q_offset : 0;  // first query seeing j0
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;
  __global const float* qbase = AT(q) + (ulong)b * Tq * ld + h * DH;
  __global const float* dbase = AT(dout) + (ulong)b * Tq * ld + h * DH;

  // k^T and v^T of the tile and the dk and dv sums (lane = key; keys past Tk are never stored).
  float16 kt[DH], vt[DH], gk[DH], gv[DH];
  {
    __global const float* krows[LANES];
    __global const float* vrows[LANES];
#pragma unroll
    for (int lane = 0; lane < LANES; ++lane) {
      const ulong off = (ulong)min(j0 + lane, Tk - 1) * ld;
      krows[lane] = kbase + off;
      vrows[lane] = vbase + off;
    }
    load_transposed(krows, kt);
    load_transposed(vrows, vt);
  }
  for (uint d = 0; d < DH; ++d) gk[d] = gv[d] = (float16)(0.0f);
  const int16 key = (int16)((int)j0) + IOTA16;
  const int16 key_ok = key < (int16)((int)klim);
  const uint per_row = (Tk + 3) / 4;
  uint i0 = qbegin;
  for (; i0 + QB <= qend; i0 += QB)
    dkdv_block(kt, vt, gk, gv, key, key_ok, i0, QB - 1, qend, causal, q_offset,
               qbase + i0 * ld, dbase + i0 * ld, AT(lse) + bh * Tq + i0,
               AT(delta) + bh * Tq + i0, scale, bh * Tq + i0, per_row, j0 / 4, op, step, seed,
               p_drop, keep_scale);
  if (i0 < qend)
    dkdv_block_tail(kt, vt, gk, gv, key, key_ok, i0, qend - 1 - i0, qend, causal, q_offset,
                    qbase + i0 * ld, dbase + i0 * ld, AT(lse) + bh * Tq + i0,
                    AT(delta) + bh * Tq + i0, scale, bh * Tq + i0, per_row, j0 / 4, op, step,
                    seed, p_drop, keep_scale);
  __global float* krows[LANES];
  __global float* vrows[LANES];
#pragma unroll
  for (int lane = 0; lane < LANES; ++lane) {
    const ulong off = ((ulong)b * Tk + min(j0 + lane, Tk - 1)) * ld + h * DH;
    krows[lane] = AT(dk) + off;
    vrows[lane] = AT(dv) + off;
  }
  if (want_dk) store_transposed(gk, (float16)(scale), beta_k, krows, Tk - j0);
  if (want_dv) store_transposed(gv, (float16)(1.0f), beta_v, vrows, Tk - j0);
}
