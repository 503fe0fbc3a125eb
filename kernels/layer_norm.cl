// Layer norm over the last dimension: y = (x - mean) * rstd * gain + bias with the biased
// variance, rstd = 1 / sqrt(var + eps); forward and backward (dx, dgain, dbias).
// Row kernels: one work-item per row in VW-wide vectors (vec.h), two-pass mean / variance.
// Column reductions for dgain / dbias: no atomics; stage 1 has one work-item per (VW columns,
// part of `rows_per_part` rows) summing its rows in order, stage 2 one work-item per column
// summing the parts in order. The part size is fixed by the host from the shape alone, so the
// same input gives the same bits on every run. No barriers, no __local memory.
// Tunables: VW (vector width 4/8/16, default 8, vec.h). The host launches fixed groups of 64
// (row kernels) and 8 x 8 (column partials).
#include "common.h"
#include "vec.h"
#include "layer_norm.h"

// Row r uses gain and bias row r % groups: groups = 1 is the plain layer norm; groups = G
// normalises [rows / G, G, C] per group with each group's own gain and bias (the mixture's
// grouped networks) in the same launch. With write_xhat, xhat gets (x - mean) * rstd too (the
// grouped backward's dgain reads it).
__kernel void layer_norm_forward(const uint rows, const uint cols, const uint groups, const float eps,
                                 CTENSOR(float, x), CTENSOR(float, gain), CTENSOR(float, bias),
                                 TENSOR(float, y), TENSOR(float, mean), TENSOR(float, rstd),
                                 const uint write_xhat, TENSOR(float, xhat)) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* xr = AT(x) + (ulong)r * cols;
  __global float* yr = AT(y) + (ulong)r * cols;
  __global float* hr = AT(xhat) + (ulong)r * cols;
  __global const float* g = AT(gain) + (ulong)(r % groups) * cols;
  __global const float* b = AT(bias) + (ulong)(r % groups) * cols;
  const float2 stats = layer_norm_stats(xr, cols, eps);
  const float m = stats.x, rs = stats.y;
  const uint nv = cols / VW * VW;
  for (uint c = 0; c < nv; c += VW) {
    const floatV h = (vloadV(0, xr + c) - m) * rs;
    vstoreV(h * vloadV(0, g + c) + vloadV(0, b + c), 0, yr + c);
    if (write_xhat) vstoreV(h, 0, hr + c);
  }
  for (uint c = nv; c < cols; ++c) {
    const float h = (xr[c] - m) * rs;
    yr[c] = h * g[c] + b[c];
    if (write_xhat) hr[c] = h;
  }
  AT(mean)[r] = m;
  AT(rstd)[r] = rs;
}

__kernel void layer_norm_backward_dx(const uint rows, const uint cols, CTENSOR(float, x),
                                     CTENSOR(float, gain), CTENSOR(float, mean),
                                     CTENSOR(float, rstd), CTENSOR(float, dy), const float beta,
                                     TENSOR(float, dx)) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* xr = AT(x) + (ulong)r * cols;
  __global const float* gr = AT(dy) + (ulong)r * cols;
  __global float* dr = AT(dx) + (ulong)r * cols;
  __global const float* w = AT(gain);
  const float m = AT(mean)[r], rs = AT(rstd)[r];
  const uint nv = cols / VW * VW;
  floatV s1v = (floatV)(0.0f), s2v = (floatV)(0.0f);
  float s1t = 0.0f, s2t = 0.0f;
  for (uint c = 0; c < nv; c += VW) {
    const floatV g = vloadV(0, gr + c) * vloadV(0, w + c);
    s1v += g;
    s2v += g * ((vloadV(0, xr + c) - m) * rs);
  }
  for (uint c = nv; c < cols; ++c) {
    const float g = gr[c] * w[c];
    s1t += g;
    s2t += g * ((xr[c] - m) * rs);
  }
  const float a1 = (hsumV(s1v) + s1t) / (float)cols, a2 = (hsumV(s2v) + s2t) / (float)cols;
  for (uint c = 0; c < nv; c += VW) {
    const floatV g = vloadV(0, gr + c) * vloadV(0, w + c);
    const floatV v = rs * (g - a1 - ((vloadV(0, xr + c) - m) * rs) * a2);
    vstoreV(beta == 0.0f ? v : beta * vloadV(0, dr + c) + v, 0, dr + c);
  }
  for (uint c = nv; c < cols; ++c) {
    const float v = rs * (gr[c] * w[c] - a1 - ((xr[c] - m) * rs) * a2);
    dr[c] = beta == 0.0f ? v : beta * dr[c] + v;
  }
}

// Stage 1: part_gain[p, c] = sum dy * xhat and part_bias[p, c] = sum dy over the rows of part p,
// in row order. Work-item (v, p) covers VW columns [v * VW, v * VW + VW) (scalar at the tail).
__kernel void layer_norm_backward_partials(const uint rows, const uint cols, const uint rows_per_part,
                                           const uint parts, CTENSOR(float, x), CTENSOR(float, mean),
                                           CTENSOR(float, rstd), CTENSOR(float, dy),
                                           TENSOR(float, part_gain), TENSOR(float, part_bias)) {
  const uint c = get_global_id(0) * VW, p = get_global_id(1);
  if (c >= cols || p >= parts) return;
  const uint begin = p * rows_per_part, end = min(rows, begin + rows_per_part);
  const ulong out = (ulong)p * cols + c;
  if (c + VW <= cols) {
    floatV sg = (floatV)(0.0f), sb = (floatV)(0.0f);
    for (uint r = begin; r < end; ++r) {
      const ulong i = (ulong)r * cols + c;
      const floatV g = vloadV(0, AT(dy) + i);
      sg += g * ((vloadV(0, AT(x) + i) - AT(mean)[r]) * AT(rstd)[r]);
      sb += g;
    }
    vstoreV(sg, 0, AT(part_gain) + out);
    vstoreV(sb, 0, AT(part_bias) + out);
  } else {
    for (uint k = 0; c + k < cols; ++k) {
      float sg = 0.0f, sb = 0.0f;
      for (uint r = begin; r < end; ++r) {
        const ulong i = (ulong)r * cols + c + k;
        const float g = AT(dy)[i];
        sg += g * ((AT(x)[i] - AT(mean)[r]) * AT(rstd)[r]);
        sb += g;
      }
      AT(part_gain)[out + k] = sg;
      AT(part_bias)[out + k] = sb;
    }
  }
}

// Stage 2: out[c] = beta * out[c] + sum_p part[p, c], for one or two outputs (write_* flags).
__kernel void column_parts_sum(const uint cols, const uint parts, CTENSOR(float, part_a),
                               const int write_a, const float beta_a, TENSOR(float, out_a),
                               CTENSOR(float, part_b), const int write_b, const float beta_b,
                               TENSOR(float, out_b)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  if (write_a) {
    float s = 0.0f;
    for (uint p = 0; p < parts; ++p) s += AT(part_a)[(ulong)p * cols + c];
    AT(out_a)[c] = beta_a == 0.0f ? s : beta_a * AT(out_a)[c] + s;
  }
  if (write_b) {
    float s = 0.0f;
    for (uint p = 0; p < parts; ++p) s += AT(part_b)[(ulong)p * cols + c];
    AT(out_b)[c] = beta_b == 0.0f ? s : beta_b * AT(out_b)[c] + s;
  }
}
