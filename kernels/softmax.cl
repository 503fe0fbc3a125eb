// Softmax and log-softmax over the last dimension, with an optional length mask, and their
// backward passes. One work-item owns one row and walks it in VW-wide vectors (PoCL turns
// them into SIMD; vector exp is several times faster than scalar): no barriers, no __local
// memory, and every sum has a fixed order (VW lane sums, then a fixed tree, then the scalar
// tail), so the same input gives the same bits.
// Mask: when `masked` != 0, row r keeps columns c < clamp(lengths[r / rows_per_length], 0, cols);
// the other columns are excluded: they get 0 (probability 0; log-softmax also writes 0 there, it
// is not a log-probability) and a zero gradient. A row with no kept column is all 0, never NaN.
// Tunables: VW (vector width 4/8/16, default 8, vec.h). The host launches 1-D groups of 64.
#include "common.h"
#include "vec.h"

inline uint kept_columns(const int masked, __global const int* lengths, const uint rows_per_length,
                         const uint r, const uint cols) {
  if (!masked) return cols;
  const int len = lengths[r / rows_per_length];
  return len <= 0 ? 0u : min((uint)len, cols);
}

// y = softmax(x) (log_out == 0) or log_softmax(x) (log_out == 1) over each row's kept columns.
__kernel void softmax_forward(const uint rows, const uint cols, const int log_out, CTENSOR(float, x),
                              TENSOR(float, y), const int masked, CTENSOR(int, lengths),
                              const uint rows_per_length) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* xr = AT(x) + (ulong)r * cols;
  __global float* yr = AT(y) + (ulong)r * cols;
  const uint n = kept_columns(masked, AT(lengths), rows_per_length, r, cols);
  for (uint c = n; c < cols; ++c) yr[c] = 0.0f;
  if (n == 0) return;
  const uint nv = n / VW * VW;  // vector part [0, nv), scalar tail [nv, n)
  float m = xr[0];
  if (nv) {
    floatV mv = vloadV(0, xr);
    for (uint c = VW; c < nv; c += VW) mv = fmax(mv, vloadV(0, xr + c));
    m = fmax(m, hmaxV(mv));
  }
  for (uint c = nv; c < n; ++c) m = fmax(m, xr[c]);
  floatV sv = (floatV)(0.0f);
  float st = 0.0f;
  if (log_out) {
    for (uint c = 0; c < nv; c += VW) sv += exp(vloadV(0, xr + c) - m);
    for (uint c = nv; c < n; ++c) st += exp(xr[c] - m);
    const float lse = m + log(hsumV(sv) + st);
    for (uint c = 0; c < nv; c += VW) vstoreV(vloadV(0, xr + c) - lse, 0, yr + c);
    for (uint c = nv; c < n; ++c) yr[c] = xr[c] - lse;
  } else {
    for (uint c = 0; c < nv; c += VW) {
      const floatV e = exp(vloadV(0, xr + c) - m);
      vstoreV(e, 0, yr + c);
      sv += e;
    }
    for (uint c = nv; c < n; ++c) {
      const float e = exp(xr[c] - m);
      yr[c] = e;
      st += e;
    }
    const float inv = 1.0f / (hsumV(sv) + st);
    for (uint c = 0; c < nv; c += VW) vstoreV(vloadV(0, yr + c) * inv, 0, yr + c);
    for (uint c = nv; c < n; ++c) yr[c] *= inv;
  }
}

// Softmax:     dx = y * (dy - sum_c dy * y)
// Log-softmax: dx = dy - exp(y) * sum_c dy
// over kept columns (excluded columns get 0); dx = beta * dx + that (beta == 0 never reads dx).
__kernel void softmax_backward(const uint rows, const uint cols, const int log_out,
                               CTENSOR(float, y), CTENSOR(float, dy), const float beta,
                               TENSOR(float, dx), const int masked, CTENSOR(int, lengths),
                               const uint rows_per_length) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* yr = AT(y) + (ulong)r * cols;
  __global const float* gr = AT(dy) + (ulong)r * cols;
  __global float* dr = AT(dx) + (ulong)r * cols;
  const uint n = kept_columns(masked, AT(lengths), rows_per_length, r, cols);
  const uint nv = n / VW * VW;
  floatV sv = (floatV)(0.0f);
  float st = 0.0f;
  if (log_out) {
    for (uint c = 0; c < nv; c += VW) sv += vloadV(0, gr + c);
    for (uint c = nv; c < n; ++c) st += gr[c];
  } else {
    for (uint c = 0; c < nv; c += VW) sv += vloadV(0, gr + c) * vloadV(0, yr + c);
    for (uint c = nv; c < n; ++c) st += gr[c] * yr[c];
  }
  const float s = hsumV(sv) + st;
  for (uint c = 0; c < nv; c += VW) {
    const floatV yv = vloadV(0, yr + c), gv = vloadV(0, gr + c);
    const floatV g = log_out ? gv - exp(yv) * s : yv * (gv - s);
    vstoreV(beta == 0.0f ? g : beta * vloadV(0, dr + c) + g, 0, dr + c);
  }
  for (uint c = nv; c < cols; ++c) {
    float g = 0.0f;
    if (c < n) g = log_out ? gr[c] - exp(yr[c]) * s : yr[c] * (gr[c] - s);
    dr[c] = beta == 0.0f ? g : beta * dr[c] + g;
  }
}
