// Random ops from the counter-based Philox RNG (philox.h), keyed by (seed, step, op): raw bits,
// inverted dropout (forward and backward) and PT's per-feature Gaussian noise; and the noise's
// statistic, the per-feature std of the prediction error (feature_std_accumulate, no RNG). Element i of an
// op always uses component i % 4 of Philox block i / 4 (momp_random_at), so a value depends
// only on the key and its index: any launch shape, any device, any replay gives the same
// values. Dropout's backward regenerates the mask from the key instead of storing it.
// Each work-item handles 8 Philox blocks = 32 consecutive elements with momp_random4x8 (8-wide
// vectors), bounds-checked at the tail; random_bits_scalar keeps the one-block path of
// momp_random4 so tests cover both.
// Tunables: none (the host launches fixed 1-D groups of 64; STD_ROW_BLOCK is part of the
// summation order, not a tunable).
#include "common.h"
#include "philox.h"

#define PER_ITEM 32  // elements per work-item: 8 blocks of 4

// out[4 j + k] = lane j of component k (block-major element order).
inline void interleave8(const float8 a, const float8 b, const float8 c, const float8 d, float* out) {
  float fa[8], fb[8], fc[8], fd[8];
  vstore8(a, 0, fa);
  vstore8(b, 0, fb);
  vstore8(c, 0, fc);
  vstore8(d, 0, fd);
  for (uint j = 0; j < 8; ++j) vstore4((float4)(fa[j], fb[j], fc[j], fd[j]), j, out);
}

// out[i] = the raw 32-bit value of element i (for tests and host-side checks).
__kernel void random_bits(const uint n, const ulong seed, const ulong step, const uint op,
                          TENSOR(uint, out)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const momp_philox8 r = momp_random4x8(seed, step, op, base / 4);
  uint xs[8], ys[8], zs[8], ws[8];
  vstore8(r.x, 0, xs);
  vstore8(r.y, 0, ys);
  vstore8(r.z, 0, zs);
  vstore8(r.w, 0, ws);
  __global uint* o = AT(out) + base;
  const uint m = min((uint)PER_ITEM, n - base);
  for (uint e = 0; e < m; ++e) {
    const uint j = e / 4, k = e % 4;
    o[e] = k == 0 ? xs[j] : (k == 1 ? ys[j] : (k == 2 ? zs[j] : ws[j]));
  }
}

// The same values through the one-block path (momp_random4), one block per work-item.
__kernel void random_bits_scalar(const uint n, const ulong seed, const ulong step, const uint op,
                                 TENSOR(uint, out)) {
  const uint b = get_global_id(0), i = b * 4;
  if (i >= n) return;
  const uint4 r = momp_random4(seed, step, op, b);
  __global uint* o = AT(out) + i;
  o[0] = r.x;
  if (i + 1 < n) o[1] = r.y;
  if (i + 2 < n) o[2] = r.z;
  if (i + 3 < n) o[3] = r.w;
}

// factor[e] = scale where the element's uniform u in (0, 1] is > p, else 0.
inline void dropout_factors(const ulong seed, const ulong step, const uint op, const uint base,
                            const float p, const float scale, float* factor) {
  const momp_philox8 r = momp_random4x8(seed, step, op, base / 4);
  const float8 s = (float8)(scale), z = (float8)(0.0f);
  interleave8(select(z, s, momp_uniform8(r.x) > p), select(z, s, momp_uniform8(r.y) > p),
              select(z, s, momp_uniform8(r.z) > p), select(z, s, momp_uniform8(r.w) > p), factor);
}

// y = x * factor (scale = 1 / (1 - p) for kept elements, 0 for dropped ones).
__kernel void dropout_forward(const uint n, const ulong seed, const ulong step, const uint op,
                              const float p, const float scale, CTENSOR(float, x), TENSOR(float, y)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  float f[PER_ITEM];
  dropout_factors(seed, step, op, base, p, scale, f);
  __global const float* xs = AT(x) + base;
  __global float* ys = AT(y) + base;
  if (base + PER_ITEM <= n) {
    for (uint e = 0; e < PER_ITEM; e += 8) vstore8(vload8(0, xs + e) * vload8(0, f + e), 0, ys + e);
  } else {
    for (uint e = 0; e < n - base; ++e) ys[e] = xs[e] * f[e];
  }
}

// dx = beta * dx + dy * factor, the factors regenerated from the same key.
__kernel void dropout_backward(const uint n, const ulong seed, const ulong step, const uint op,
                               const float p, const float scale, CTENSOR(float, dy),
                               const float beta, TENSOR(float, dx)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  float f[PER_ITEM];
  dropout_factors(seed, step, op, base, p, scale, f);
  __global const float* gs = AT(dy) + base;
  __global float* ds = AT(dx) + base;
  if (base + PER_ITEM <= n) {
    for (uint e = 0; e < PER_ITEM; e += 8) {
      const float8 g = vload8(0, gs + e) * vload8(0, f + e);
      vstore8(beta == 0.0f ? g : beta * vload8(0, ds + e) + g, 0, ds + e);
    }
  } else {
    for (uint e = 0; e < n - base; ++e) {
      const float g = gs[e] * f[e];
      ds[e] = beta == 0.0f ? g : beta * ds[e] + g;
    }
  }
}

// y[i] = x[i] + rate * z[i] * stds[i % cols], z ~ N(0, 1) by Box-Muller on each block's
// uniforms: (u0, u1) -> components 0 and 1, (u2, u3) -> components 2 and 3, with cospi / sinpi
// so the angle 2 pi u is exact. With zero_last != 0, z = 0 in the last column (PT's counter).
__kernel void feature_noise(const uint n, const uint cols, const ulong seed, const ulong step,
                            const uint op, const float rate, const int zero_last, CTENSOR(float, x),
                            CTENSOR(float, stds), TENSOR(float, y)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const momp_philox8 r = momp_random4x8(seed, step, op, base / 4);
  const float8 ra = sqrt(-2.0f * log(momp_uniform8(r.x))), rb = sqrt(-2.0f * log(momp_uniform8(r.z)));
  const float8 aa = 2.0f * momp_uniform8(r.y), ab = 2.0f * momp_uniform8(r.w);
  float z[PER_ITEM];
  interleave8(ra * cospi(aa), ra * sinpi(aa), rb * cospi(ab), rb * sinpi(ab), z);
  const uint m = min((uint)PER_ITEM, n - base);
  uint c = base % cols;
  for (uint e = 0; e < m; ++e) {
    const float ze = (zero_last && c == cols - 1) ? 0.0f : z[e];
    AT(y)[base + e] = AT(x)[base + e] + rate * ze * AT(stds)[c];
    c = c + 1 == cols ? 0 : c + 1;
  }
}

// acc[c] += sqrt(sum_n (e_nc - mean_c)^2 / (rows - 1)), e = pred - target, over the rows of
// row-major [rows, cols] tensors: PT's per-batch noise statistic, the unbiased std of each
// feature over all B x T rows, padded ones included (docs/model.md, Gaussian noise
// augmentation). One work-item per column, two passes: the mean, then the squared deviations
// (which, unlike E[e^2] - mean^2, cannot cancel). Each pass sums blocks of STD_ROW_BLOCK rows
// and then the block sums, in a fixed order: a float error of about STD_ROW_BLOCK + rows /
// STD_ROW_BLOCK roundings instead of rows, and the same bits on every run. Adjacent work-items
// read adjacent columns of a row.
#define STD_ROW_BLOCK 64

__kernel void feature_std_accumulate(const uint rows, const uint cols, CTENSOR(float, pred),
                                     CTENSOR(float, target), TENSOR(float, acc)) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  __global const float* p = AT(pred) + c;
  __global const float* t = AT(target) + c;
  float sum = 0.0f;
  for (uint b = 0; b < rows; b += STD_ROW_BLOCK) {
    const uint end = min(rows, b + STD_ROW_BLOCK);
    float block = 0.0f;
    for (uint n = b; n < end; ++n) block += p[n * cols] - t[n * cols];
    sum += block;
  }
  const float mean = sum / (float)rows;
  float squares = 0.0f;
  for (uint b = 0; b < rows; b += STD_ROW_BLOCK) {
    const uint end = min(rows, b + STD_ROW_BLOCK);
    float block = 0.0f;
    for (uint n = b; n < end; ++n) {
      const float d = (p[n * cols] - t[n * cols]) - mean;
      block += d * d;
    }
    squares += block;
  }
  AT(acc)[c] += sqrt(squares / (float)(rows - 1));
}
