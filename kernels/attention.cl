// Fused multi-head scaled-dot-product attention: forward (online softmax, stores the per-row
// logsumexp) and backward (dq per query row, dk/dv per key quad, no atomics). Layout and math
// in docs/attention.md; launchers in core/attention.cpp.
//
// q [B, Tq, H*DH], k and v [B, Tk, H*DH], o [B, Tq, H*DH]: heads interleaved in the last
// dimension, so head h of row t is the DH values at t*H*DH + h*DH. lse and delta are [B, H, Tq].
// Masks: causal (query t sees keys 0..q_offset+t), key lengths (keys >= klen[b] hidden), query
// lengths (rows >= qlen[b] give 0 and get no gradient). A row that sees no key gives 0.
// Dropout on the attention weights: element (row r = (b*H+h)*Tq+t, key j) is kept when
// momp_uniform(component j%4 of momp_random4(seed, step, op, r*(Tk4/4) + j/4)) > p_drop, with
// Tk4 = Tk rounded up to 4, and kept weights are scaled by keep_scale = 1/(1-p_drop).
//
// CPU-shaped for PoCL: one work-item per (b, h, query row) [per (b, h, 4 keys) for dk/dv] with
// its state in private vectors, no __local memory, no barriers, inner loops unrolled; every
// reduction runs in a fixed order, so the same input gives the same bits.
// Tunables (-D, set by core/attention.cpp):
//   DH       head size (required)
//   VW       vector width, 1, 2, 4, 8 or 16; must divide DH (default 4)
//   KB       keys per block of the online softmax and of dq (default 8; a multiple of 4 when
//            DROPOUT, so each Philox call covers 4 keys of one row)
//   DROPOUT  0: no dropout code at all; 1: dropout with p_drop, keep_scale and the RNG key
#include "common.h"
#include "philox.h"

#ifndef DH
#error "attention.cl needs -D DH=<head size>"
#endif
#ifndef VW
#define VW 4
#endif
#ifndef KB
#define KB 8
#endif
#ifndef DROPOUT
#define DROPOUT 0
#endif

#if DH % VW != 0
#error "VW must divide DH"
#endif
#if DROPOUT && KB % 4 != 0
#error "KB must be a multiple of 4 with DROPOUT"
#endif
#define NC (DH / VW)

#if VW == 16
#define floatv float16
#define VLOAD(p) vload16(0, p)
#define VSTORE(x, p) vstore16(x, 0, p)
inline float hsum(const float16 x) {
  const float8 a = x.lo + x.hi;
  const float4 b = a.lo + a.hi;
  const float2 c = b.lo + b.hi;
  return c.x + c.y;
}
#elif VW == 8
#define floatv float8
#define VLOAD(p) vload8(0, p)
#define VSTORE(x, p) vstore8(x, 0, p)
inline float hsum(const float8 x) {
  const float4 b = x.lo + x.hi;
  const float2 c = b.lo + b.hi;
  return c.x + c.y;
}
#elif VW == 4
#define floatv float4
#define VLOAD(p) vload4(0, p)
#define VSTORE(x, p) vstore4(x, 0, p)
inline float hsum(const float4 x) {
  const float2 c = x.lo + x.hi;
  return c.x + c.y;
}
#elif VW == 2
#define floatv float2
#define VLOAD(p) vload2(0, p)
#define VSTORE(x, p) vstore2(x, 0, p)
inline float hsum(const float2 x) { return x.x + x.y; }
#elif VW == 1
#define floatv float
#define VLOAD(p) (*(p))
#define VSTORE(x, p) (*(p) = (x))
inline float hsum(const float x) { return x; }
#else
#error "VW must be 1, 2, 4, 8 or 16"
#endif

// Keys [0, n) of batch b not hidden by the key-length mask.
inline uint key_limit(const uint Tk, const int use_klen, __global const int* klen, const uint b) {
  return use_klen ? min(Tk, (uint)max(klen[b], 0)) : Tk;
}

// Query rows [0, n) of batch b that are real (the rest are padding).
inline uint query_limit(const uint Tq, const int use_qlen, __global const int* qlen, const uint b) {
  return use_qlen ? min(Tq, (uint)max(qlen[b], 0)) : Tq;
}

// Keys [0, n) that query row t of batch b sees: 0 for a padded row.
inline uint visible_keys(const uint t, const uint b, const uint Tq, const uint Tk,
                         const uint q_offset, const int causal, const int use_klen,
                         __global const int* klen, const int use_qlen, __global const int* qlen) {
  if (t >= query_limit(Tq, use_qlen, qlen, b)) return 0;
  uint n = key_limit(Tk, use_klen, klen, b);
  if (causal) n = min(n, q_offset + t + 1);
  return n;
}

#if DROPOUT
// Dropout factors (0 or keep_scale) of keys j4*4 .. j4*4+3 of row r.
inline float4 dropout4(const ulong seed, const ulong step, const uint op, const uint r,
                       const uint Tk, const uint j4, const float p_drop, const float keep_scale) {
  const uint4 bits = momp_random4(seed, step, op, r * ((Tk + 3) / 4) + j4);
  return (float4)(momp_uniform(bits.x) > p_drop ? keep_scale : 0.0f,
                  momp_uniform(bits.y) > p_drop ? keep_scale : 0.0f,
                  momp_uniform(bits.z) > p_drop ? keep_scale : 0.0f,
                  momp_uniform(bits.w) > p_drop ? keep_scale : 0.0f);
}
#endif

// One work-item per row r = (b*H + h)*Tq + t. Keys in blocks of KB: the block's scores, one
// rescale of the running sum, then the weighted values. o = sum_j softmax_j * drop_j * v_j,
// lse[r] = max + log(sum) of the scaled scores (0 for a row that sees no key; never read).
// store_lse 0: lse is not written (inference).
__kernel void attention_forward(
    const uint B, const uint H, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), CTENSOR(float, k),
    CTENSOR(float, v), TENSOR(float, o), const int store_lse, TENSOR(float, lse)) {
  const uint r = get_global_id(0);
  if (r >= B * H * Tq) return;
  const uint t = r % Tq, bh = r / Tq, h = bh % H, b = bh / H;
  const ulong ld = (ulong)H * DH;
  const uint kend = visible_keys(t, b, Tq, Tk, q_offset, causal, use_klen, AT(klen), use_qlen,
                                 AT(qlen));
  __global const float* qrow = AT(q) + ((ulong)b * Tq + t) * ld + h * DH;
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;
  __global float* orow = AT(o) + ((ulong)b * Tq + t) * ld + h * DH;

  floatv qv[NC], acc[NC];
#pragma unroll
  for (int c = 0; c < NC; ++c) {
    qv[c] = VLOAD(qrow + c * VW) * scale;  // PT scales q before q k^T
    acc[c] = (floatv)(0.0f);
  }
  float m = -INFINITY, l = 0.0f;
  for (uint j0 = 0; j0 < kend; j0 += KB) {
    __global const float* kr[KB];
    __global const float* vr[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      const ulong row = min(j0 + jj, kend - 1);  // the tail re-reads the last key, then masks it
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
    float s[KB];
    float mb = m;
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      s[jj] = j0 + jj < kend ? hsum(sacc[jj]) : -INFINITY;
      mb = fmax(mb, s[jj]);
    }
    const float alpha = exp(m - mb);  // 0 on the first block (m = -inf)
    float p[KB];
    float psum = 0.0f;
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      p[jj] = exp(s[jj] - mb);
      psum += p[jj];
    }
    l = l * alpha + psum;
    m = mb;
#if DROPOUT
#pragma unroll
    for (int j4 = 0; j4 < KB / 4; ++j4) {
      const float4 f = dropout4(seed, step, op, r, Tk, j0 / 4 + j4, p_drop, keep_scale);
      p[4 * j4] *= f.x;
      p[4 * j4 + 1] *= f.y;
      p[4 * j4 + 2] *= f.z;
      p[4 * j4 + 3] *= f.w;
    }
#endif
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      floatv a = acc[c] * alpha;
#pragma unroll
      for (int jj = 0; jj < KB; ++jj) a = fma((floatv)(p[jj]), VLOAD(vr[jj] + c * VW), a);
      acc[c] = a;
    }
  }
  const float inv = kend > 0 ? 1.0f / l : 0.0f;
#pragma unroll
  for (int c = 0; c < NC; ++c) VSTORE(acc[c] * inv, orow + c * VW);
  if (store_lse) AT(lse)[r] = kend > 0 ? m + log(l) : 0.0f;
}

// Backward, part 1: one work-item per query row r. delta[r] = do . o (the row sum of
// P * dP that the softmax backward needs), then dq = scale * sum_j dS_j k_j with
// dS_j = P_j (drop_j dA_j - delta), P_j = exp(s_j - lse), dA_j = do . v_j.
// dq = beta * dq + that (beta 0 never reads dq); want_dq 0 only writes delta.
__kernel void attention_backward_dq(
    const uint B, const uint H, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), CTENSOR(float, k),
    CTENSOR(float, v), CTENSOR(float, o), CTENSOR(float, dout), CTENSOR(float, lse),
    TENSOR(float, delta), const int want_dq, const float beta, TENSOR(float, dq)) {
  const uint r = get_global_id(0);
  if (r >= B * H * Tq) return;
  const uint t = r % Tq, bh = r / Tq, h = bh % H, b = bh / H;
  const ulong ld = (ulong)H * DH;
  const ulong row_off = ((ulong)b * Tq + t) * ld + h * DH;
  const uint kend = visible_keys(t, b, Tq, Tk, q_offset, causal, use_klen, AT(klen), use_qlen,
                                 AT(qlen));
  __global const float* qrow = AT(q) + row_off;
  __global const float* drow = AT(dout) + row_off;
  __global const float* orow = AT(o) + row_off;
  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;

  floatv qv[NC], dv[NC], acc[NC];
  floatv dsum = (floatv)(0.0f);
#pragma unroll
  for (int c = 0; c < NC; ++c) {
    qv[c] = VLOAD(qrow + c * VW) * scale;
    dv[c] = VLOAD(drow + c * VW);
    dsum = fma(dv[c], VLOAD(orow + c * VW), dsum);
    acc[c] = (floatv)(0.0f);
  }
  const float D = kend > 0 ? hsum(dsum) : 0.0f;
  AT(delta)[r] = D;
  if (!want_dq) return;
  const float L = AT(lse)[r];
  for (uint j0 = 0; j0 < kend; j0 += KB) {
    __global const float* kr[KB];
    __global const float* vr[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      const ulong row = min(j0 + jj, kend - 1);
      kr[jj] = kbase + row * ld;
      vr[jj] = vbase + row * ld;
    }
    floatv sacc[KB], aacc[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) sacc[jj] = aacc[jj] = (floatv)(0.0f);
#pragma unroll
    for (int c = 0; c < NC; ++c)
#pragma unroll
      for (int jj = 0; jj < KB; ++jj) {
        sacc[jj] = fma(qv[c], VLOAD(kr[jj] + c * VW), sacc[jj]);
        aacc[jj] = fma(dv[c], VLOAD(vr[jj] + c * VW), aacc[jj]);
      }
    float da[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) da[jj] = hsum(aacc[jj]);
#if DROPOUT
#pragma unroll
    for (int j4 = 0; j4 < KB / 4; ++j4) {
      const float4 f = dropout4(seed, step, op, r, Tk, j0 / 4 + j4, p_drop, keep_scale);
      da[4 * j4] *= f.x;
      da[4 * j4 + 1] *= f.y;
      da[4 * j4 + 2] *= f.z;
      da[4 * j4 + 3] *= f.w;
    }
#endif
    float ds[KB];
#pragma unroll
    for (int jj = 0; jj < KB; ++jj) {
      const float p = j0 + jj < kend ? exp(hsum(sacc[jj]) - L) : 0.0f;
      ds[jj] = p * (da[jj] - D);
    }
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      floatv a = acc[c];
#pragma unroll
      for (int jj = 0; jj < KB; ++jj) a = fma((floatv)(ds[jj]), VLOAD(kr[jj] + c * VW), a);
      acc[c] = a;
    }
  }
  __global float* dqrow = AT(dq) + row_off;
#pragma unroll
  for (int c = 0; c < NC; ++c) {
    const floatv g = acc[c] * scale;
    VSTORE(beta == 0.0f ? g : fma((floatv)(beta), VLOAD(dqrow + c * VW), g), dqrow + c * VW);
  }
}

// Backward, part 2: one work-item per (b, h, keys 4w .. 4w+3), looping over the queries that
// see them in increasing order: dv_j = sum_i drop_ij P_ij do_i, dk_j = sum_i dS_ij scale q_i,
// with P_ij = exp(s_ij - lse_i) and dS_ij = P_ij (drop_ij do_i . v_j - delta_i). Four keys per
// item share each query row's loads and one Philox call. Hidden keys get zero gradient.
// dk = beta_k * dk + .., dv = beta_v * dv + .. (beta 0 never reads); want_dk/want_dv 0 skip
// the store.
__kernel void attention_backward_dkdv(
    const uint B, const uint H, const uint Tq, const uint Tk, const uint q_offset,
    const int causal, const float scale, const int use_klen, CTENSOR(int, klen),
    const int use_qlen, CTENSOR(int, qlen), const float p_drop, const float keep_scale,
    const ulong seed, const ulong step, const uint op, CTENSOR(float, q), CTENSOR(float, k),
    CTENSOR(float, v), CTENSOR(float, dout), CTENSOR(float, lse), CTENSOR(float, delta),
    const int want_dk, const float beta_k, TENSOR(float, dk), const int want_dv,
    const float beta_v, TENSOR(float, dv)) {
  const uint quads = (Tk + 3) / 4;
  const uint gid = get_global_id(0);
  if (gid >= B * H * quads) return;
  const uint w = gid % quads, bh = gid / quads, h = bh % H, b = bh / H;
  const uint j0 = 4 * w;
  const ulong ld = (ulong)H * DH;
  const uint klim = key_limit(Tk, use_klen, AT(klen), b);
  const uint qend = klim > j0 ? query_limit(Tq, use_qlen, AT(qlen), b) : 0;
  // The first query that sees key j0 (the quad's smallest key).
  const uint qbegin = causal && j0 > q_offset ? j0 - q_offset : 0;

  __global const float* kbase = AT(k) + (ulong)b * Tk * ld + h * DH;
  __global const float* vbase = AT(v) + (ulong)b * Tk * ld + h * DH;
  floatv kk[4][NC], vv[4][NC], gk[4][NC], gv[4][NC];
#pragma unroll
  for (int jj = 0; jj < 4; ++jj) {
    const ulong row = min(j0 + jj, Tk - 1);
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      kk[jj][c] = VLOAD(kbase + row * ld + c * VW);
      vv[jj][c] = VLOAD(vbase + row * ld + c * VW);
      gk[jj][c] = gv[jj][c] = (floatv)(0.0f);
    }
  }
  for (uint i = qbegin; i < qend; ++i) {
    const ulong row_off = ((ulong)b * Tq + i) * ld + h * DH;
    __global const float* qrow = AT(q) + row_off;
    __global const float* drow = AT(dout) + row_off;
    const uint r = bh * Tq + i;
    const float L = AT(lse)[r], D = AT(delta)[r];
    floatv sacc[4], aacc[4];
#pragma unroll
    for (int jj = 0; jj < 4; ++jj) sacc[jj] = aacc[jj] = (floatv)(0.0f);
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      const floatv qc = VLOAD(qrow + c * VW) * scale, dc = VLOAD(drow + c * VW);
#pragma unroll
      for (int jj = 0; jj < 4; ++jj) {
        sacc[jj] = fma(qc, kk[jj][c], sacc[jj]);
        aacc[jj] = fma(dc, vv[jj][c], aacc[jj]);
      }
    }
    const uint seen = causal ? min(klim, q_offset + i + 1) : klim;  // keys [0, seen) visible
#if DROPOUT
    const float4 f4 = dropout4(seed, step, op, r, Tk, w, p_drop, keep_scale);
    const float f[4] = {f4.x, f4.y, f4.z, f4.w};
#endif
    float pa[4], ds[4];
#pragma unroll
    for (int jj = 0; jj < 4; ++jj) {
      const float p = j0 + jj < seen ? exp(hsum(sacc[jj]) - L) : 0.0f;
#if DROPOUT
      pa[jj] = p * f[jj];
      ds[jj] = p * (hsum(aacc[jj]) * f[jj] - D);
#else
      pa[jj] = p;
      ds[jj] = p * (hsum(aacc[jj]) - D);
#endif
    }
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      const floatv qc = VLOAD(qrow + c * VW) * scale, dc = VLOAD(drow + c * VW);
#pragma unroll
      for (int jj = 0; jj < 4; ++jj) {
        gv[jj][c] = fma((floatv)(pa[jj]), dc, gv[jj][c]);
        gk[jj][c] = fma((floatv)(ds[jj]), qc, gk[jj][c]);
      }
    }
  }
#pragma unroll
  for (int jj = 0; jj < 4; ++jj) {
    if (j0 + jj >= Tk) break;
    const ulong off = ((ulong)b * Tk + j0 + jj) * ld + h * DH;
    __global float* dkrow = AT(dk) + off;
    __global float* dvrow = AT(dv) + off;
#pragma unroll
    for (int c = 0; c < NC; ++c) {
      if (want_dk)
        VSTORE(beta_k == 0.0f ? gk[jj][c] : fma((floatv)(beta_k), VLOAD(dkrow + c * VW), gk[jj][c]),
               dkrow + c * VW);
      if (want_dv)
        VSTORE(beta_v == 0.0f ? gv[jj][c] : fma((floatv)(beta_v), VLOAD(dvrow + c * VW), gv[jj][c]),
               dvrow + c * VW);
    }
  }
}
