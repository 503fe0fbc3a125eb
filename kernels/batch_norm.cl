// Masked batch norm over the valid frames of x [B, T, C] (SLT's MaskedNorm around
// BatchNorm1d): frame (b, t) is valid when t < clamp(lengths[b], 0, T); rows are r = b * T + t.
// Training: batch statistics over the N valid frames (biased variance for normalisation),
// running statistics updated with momentum and the unbiased variance (N / (N - 1)), as
// PyTorch does; padded frames pass through unchanged (MaskedNorm scatters only valid frames).
// Eval: every frame normalised with the running statistics.
// Column statistics and gradient sums use no atomics: stage 1 has one work-item per (VW
// channels, part of `rows_per_part` rows) summing its rows in order, stage 2 one work-item per column
// summing the parts in order; the part size is fixed by the host from the shape, so results
// are bit-identical on every run. No barriers, no __local memory.
// Tunables: VW (vector width 4/8/16 of the per-row kernels, default 8, vec.h). The host
// launches fixed groups of 64 (column kernels) and 8 x 32 (per-row kernels).
#include "common.h"
#include "vec.h"

// Valid frames of sequence b: clamp(lengths[b], 0, T), or T without the mask.
inline uint seq_len(const int use_mask, __global const int* lengths, const uint T, const uint b) {
  if (!use_mask) return T;
  const int len = lengths[b];
  return len <= 0 ? 0u : min((uint)len, T);
}

// part[p, c] = sum over the valid rows of part p of (x - centre[c])^power, power 1 or 2
// (centre is ignored for power 1), in row order. Work-item (v, p) covers VW channels
// [v * VW, v * VW + VW) (one at a time at the tail).
__kernel void bn_partials(const uint rows, const uint cols, const uint T, const uint rows_per_part,
                          const uint parts, const int use_mask, CTENSOR(int, lengths),
                          CTENSOR(float, x), const int power, CTENSOR(float, centre),
                          TENSOR(float, part)) {
  const uint c0 = get_global_id(0) * VW, p = get_global_id(1);
  if (c0 >= cols || p >= parts) return;
  const uint begin = p * rows_per_part, end = min(rows, begin + rows_per_part);
  const bool full = c0 + VW <= cols;
  for (uint c = c0; c < (full ? c0 + 1 : cols); ++c) {  // one vector pass, or the scalar tail
    const floatV m = power == 2 ? (full ? vloadV(0, AT(centre) + c) : (floatV)(AT(centre)[c])) : (floatV)(0.0f);
    floatV s = (floatV)(0.0f);
    uint b = begin / T, t = begin % T, len = seq_len(use_mask, AT(lengths), T, b);
    for (uint r = begin; r < end; ++r, ++t) {
      if (t == T) {  // next sequence (read only for rows that exist)
        t = 0;
        len = seq_len(use_mask, AT(lengths), T, ++b);
      }
      if (t >= len) continue;
      __global const float* xr = AT(x) + (ulong)r * cols + c;
      const floatV v = (full ? vloadV(0, xr) : (floatV)(xr[0])) - m;
      s += power == 2 ? v * v : v;
    }
    if (full) vstoreV(s, 0, AT(part) + (ulong)p * cols + c);
    else AT(part)[(ulong)p * cols + c] = s.s0;
  }
}

// Valid frames: sum of clamp(lengths[b], 0, T) in order.
inline uint valid_count(__global const int* lengths, const uint B, const uint T) {
  uint n = 0;
  for (uint b = 0; b < B; ++b) n += seq_len(1, lengths, T, b);
  return n;
}

// mean[c] = sum_p part[p, c] / N (0 when N == 0); count[0] = N (as float, for the backward).
__kernel void bn_mean(const uint cols, const uint parts, const uint B, const uint T,
                      CTENSOR(int, lengths), CTENSOR(float, part), TENSOR(float, mean),
                      TENSOR(float, count)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  const uint n = valid_count(AT(lengths), B, T);
  float s = 0.0f;
  for (uint p = 0; p < parts; ++p) s += AT(part)[(ulong)p * cols + c];
  AT(mean)[c] = n ? s / (float)n : 0.0f;
  if (c == 0) AT(count)[0] = (float)n;
}

// var = sum_p part[p, c] / N (biased); rstd = 1 / sqrt(var + eps); when N > 0 the running
// statistics move by momentum towards (mean, var * N / max(N - 1, 1)).
__kernel void bn_finish(const uint cols, const uint parts, const float eps, const float momentum,
                        CTENSOR(float, part), CTENSOR(float, mean), CTENSOR(float, count),
                        TENSOR(float, rstd), TENSOR(float, running_mean), TENSOR(float, running_var)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  const float n = AT(count)[0];
  float s = 0.0f;
  for (uint p = 0; p < parts; ++p) s += AT(part)[(ulong)p * cols + c];
  const float var = n > 0.0f ? s / n : 0.0f;
  AT(rstd)[c] = 1.0f / sqrt(var + eps);
  if (n > 0.0f) {
    const float unbiased = var * n / fmax(n - 1.0f, 1.0f);
    AT(running_mean)[c] = (1.0f - momentum) * AT(running_mean)[c] + momentum * AT(mean)[c];
    AT(running_var)[c] = (1.0f - momentum) * AT(running_var)[c] + momentum * unbiased;
  }
}

// Eval statistics: mean = running_mean, rstd = 1 / sqrt(running_var + eps).
__kernel void bn_eval_stats(const uint cols, const float eps, CTENSOR(float, running_mean),
                            CTENSOR(float, running_var), TENSOR(float, mean), TENSOR(float, rstd)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  AT(mean)[c] = AT(running_mean)[c];
  AT(rstd)[c] = 1.0f / sqrt(AT(running_var)[c] + eps);
}

// y = (x - mean) * rstd * gain + bias on valid frames (all frames when use_mask == 0), x
// elsewhere. Work-item (v, r): VW channels [v * VW, v * VW + VW) of row r.
__kernel void bn_apply(const uint rows, const uint cols, const uint T, const int use_mask,
                       CTENSOR(int, lengths), CTENSOR(float, x), CTENSOR(float, mean),
                       CTENSOR(float, rstd), CTENSOR(float, gain), CTENSOR(float, bias),
                       TENSOR(float, y)) {
  const uint c = get_global_id(0) * VW, r = get_global_id(1);
  if (c >= cols || r >= rows) return;
  __global const float* xr = AT(x) + (ulong)r * cols;
  __global float* yr = AT(y) + (ulong)r * cols;
  const bool valid = r % T < seq_len(use_mask, AT(lengths), T, r / T);
  if (c + VW <= cols) {
    const floatV v = vloadV(0, xr + c);
    vstoreV(valid ? (v - vloadV(0, AT(mean) + c)) * vloadV(0, AT(rstd) + c) * vloadV(0, AT(gain) + c) +
                        vloadV(0, AT(bias) + c)
                  : v,
            0, yr + c);
  } else {
    for (uint k = c; k < cols; ++k)
      yr[k] = valid ? (xr[k] - AT(mean)[k]) * AT(rstd)[k] * AT(gain)[k] + AT(bias)[k] : xr[k];
  }
}

// Backward stage 1: part_g[p, c] = sum dy * xhat, part_b[p, c] = sum dy over the valid rows of
// part p, in row order; work-items as bn_partials.
__kernel void bn_backward_partials(const uint rows, const uint cols, const uint T,
                                   const uint rows_per_part, const uint parts, const int use_mask,
                                   CTENSOR(int, lengths), CTENSOR(float, x), CTENSOR(float, mean),
                                   CTENSOR(float, rstd), CTENSOR(float, dy), TENSOR(float, part_g),
                                   TENSOR(float, part_b)) {
  const uint c0 = get_global_id(0) * VW, p = get_global_id(1);
  if (c0 >= cols || p >= parts) return;
  const uint begin = p * rows_per_part, end = min(rows, begin + rows_per_part);
  const bool full = c0 + VW <= cols;
  for (uint c = c0; c < (full ? c0 + 1 : cols); ++c) {
    const floatV m = full ? vloadV(0, AT(mean) + c) : (floatV)(AT(mean)[c]);
    const floatV rs = full ? vloadV(0, AT(rstd) + c) : (floatV)(AT(rstd)[c]);
    floatV sg = (floatV)(0.0f), sb = (floatV)(0.0f);
    uint b = begin / T, t = begin % T, len = seq_len(use_mask, AT(lengths), T, b);
    for (uint r = begin; r < end; ++r, ++t) {
      if (t == T) {
        t = 0;
        len = seq_len(use_mask, AT(lengths), T, ++b);
      }
      if (t >= len) continue;
      const ulong i = (ulong)r * cols + c;
      const floatV g = full ? vloadV(0, AT(dy) + i) : (floatV)(AT(dy)[i]);
      const floatV xv = full ? vloadV(0, AT(x) + i) : (floatV)(AT(x)[i]);
      sg += g * ((xv - m) * rs);
      sb += g;
    }
    const ulong o = (ulong)p * cols + c;
    if (full) {
      vstoreV(sg, 0, AT(part_g) + o);
      vstoreV(sb, 0, AT(part_b) + o);
    } else {
      AT(part_g)[o] = sg.s0;
      AT(part_b)[o] = sb.s0;
    }
  }
}

// Backward stage 2: sum_g[c], sum_b[c] over the parts in order, and when asked
// dgain = beta_g * dgain + sum_g, dbias = beta_b * dbias + sum_b.
__kernel void bn_backward_sums(const uint cols, const uint parts, CTENSOR(float, part_g),
                               CTENSOR(float, part_b), TENSOR(float, sum_g), TENSOR(float, sum_b),
                               const int write_gain, const float beta_g, TENSOR(float, dgain),
                               const int write_bias, const float beta_b, TENSOR(float, dbias)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  float sg = 0.0f, sb = 0.0f;
  for (uint p = 0; p < parts; ++p) {
    sg += AT(part_g)[(ulong)p * cols + c];
    sb += AT(part_b)[(ulong)p * cols + c];
  }
  AT(sum_g)[c] = sg;
  AT(sum_b)[c] = sb;
  if (write_gain) AT(dgain)[c] = beta_g == 0.0f ? sg : beta_g * AT(dgain)[c] + sg;
  if (write_bias) AT(dbias)[c] = beta_b == 0.0f ? sb : beta_b * AT(dbias)[c] + sb;
}

// dx = beta * dx + g where, with xhat = (x - mean) * rstd:
//   training, valid frame: gain * rstd * (dy - sum_b / N - xhat * sum_g / N)
//   training, padded frame: dy (the frame passed through)
//   eval: gain * rstd * dy (running statistics are constants)
// Work-item (v, r): VW channels of row r, as bn_apply.
inline floatV bn_dx(const int mode, const floatV d, const floatV x, const floatV m, const floatV rs,
                    const floatV w, const floatV sg, const floatV sb, const float inv_n) {
  if (mode == 0) return w * rs * d;
  if (mode == 1) return d;
  return w * rs * (d - sb * inv_n - ((x - m) * rs) * sg * inv_n);
}

__kernel void bn_backward_dx(const uint rows, const uint cols, const uint T, const int train,
                             CTENSOR(int, lengths), CTENSOR(float, x), CTENSOR(float, mean),
                             CTENSOR(float, rstd), CTENSOR(float, gain), CTENSOR(float, sum_g),
                             CTENSOR(float, sum_b), CTENSOR(float, count), CTENSOR(float, dy),
                             const float beta, TENSOR(float, dx)) {
  const uint c = get_global_id(0) * VW, r = get_global_id(1);
  if (c >= cols || r >= rows) return;
  // mode 0: eval; 1: training, padded frame; 2: training, valid frame (then N >= 1).
  const int mode = !train ? 0 : (r % T < seq_len(1, AT(lengths), T, r / T) ? 2 : 1);
  const float inv_n = mode == 2 ? 1.0f / AT(count)[0] : 0.0f;
  const ulong o = (ulong)r * cols;
  if (c + VW <= cols) {
    const floatV g = bn_dx(mode, vloadV(0, AT(dy) + o + c), vloadV(0, AT(x) + o + c), vloadV(0, AT(mean) + c),
                           vloadV(0, AT(rstd) + c), vloadV(0, AT(gain) + c), vloadV(0, AT(sum_g) + c),
                           vloadV(0, AT(sum_b) + c), inv_n);
    vstoreV(beta == 0.0f ? g : beta * vloadV(0, AT(dx) + o + c) + g, 0, AT(dx) + o + c);
  } else {
    for (uint k = c; k < cols; ++k) {
      const float g = bn_dx(mode, (floatV)(AT(dy)[o + k]), (floatV)(AT(x)[o + k]), (floatV)(AT(mean)[k]),
                            (floatV)(AT(rstd)[k]), (floatV)(AT(gain)[k]), (floatV)(AT(sum_g)[k]),
                            (floatV)(AT(sum_b)[k]), inv_n).s0;
      AT(dx)[o + k] = beta == 0.0f ? g : beta * AT(dx)[o + k] + g;
    }
  }
}
