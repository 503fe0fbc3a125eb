// Optimizer kernels over a parameter group's flat buffers (core/params.hpp): Adam / AdamW in one
// launch per group, the global gradient norm for clipping (per-group partial sums of squares
// over contiguous chunks, then one work-item adding every partial in a fixed order), and the
// NaN/Inf flag.
// The clip factor is computed here and read by adam_step from a device buffer, so clipping
// needs no host round trip; the learning rate and bias corrections are plain arguments, so a
// new lr never recompiles anything.
// Tunables: none (the host fixes group sizes and the partial count, which the bits depend on).
#include "common.h"

// partial[p] = sum of g[i]^2 over the contiguous chunk [p * chunk, (p + 1) * chunk) ∩ [0, n).
// CPU-shaped: each work-item streams its own chunk with float8 loads into 8 lane accumulators,
// added pairwise at the end (a fixed order); chunk is a multiple of 8 chosen by the host.
__kernel void sumsq_partials(const uint n, const uint chunk, const uint parts, CTENSOR(float, g),
                             TENSOR(float, partial)) {
  const uint p = get_global_id(0);
  if (p >= parts) return;
  const uint begin = min(n, p * chunk), end = min(n, begin + chunk);
  __global const float* x = AT(g) + begin;
  const uint len = end - begin, nv = len / 8;
  float8 acc = (float8)(0.0f);
  for (uint k = 0; k < nv; ++k) {
    const float8 v = vload8(k, x);
    acc += v * v;
  }
  float s = ((acc.s0 + acc.s1) + (acc.s2 + acc.s3)) + ((acc.s4 + acc.s5) + (acc.s6 + acc.s7));
  for (uint i = nv * 8; i < len; ++i) s += x[i] * x[i];
  AT(partial)[p] = s;
}

// norm[0] = sqrt(sum of partial[0..count) in index order). With max_norm > 0, PyTorch's
// clip_grad_norm_: factor = min(1, max_norm / (norm + 1e-6)), NaN when the norm is NaN (so a bad
// gradient poisons the step visibly rather than silently); with max_norm <= 0, factor = 1.
__kernel void grad_norm_final(const uint count, CTENSOR(float, partial), const float max_norm,
                              TENSOR(float, norm), TENSOR(float, factor)) {
  if (get_global_id(0) != 0) return;
  float acc = 0.0f;
  for (uint p = 0; p < count; ++p) acc += AT(partial)[p];
  const float nrm = sqrt(acc);
  AT(norm)[0] = nrm;
  float f = 1.0f;
  if (max_norm > 0.0f) {
    const float coef = max_norm / (nrm + 1e-6f);
    f = (coef < 1.0f || isnan(coef)) ? coef : 1.0f;
  }
  AT(factor)[0] = f;
}

// One Adam step on n values, PyTorch's formulation:
//   g  = grad * clip[0] + l2 * p            (l2: Adam's coupled weight decay, 0 for AdamW)
//   m  = beta1 m + (1 - beta1) g;  v = beta2 v + (1 - beta2) g^2
// (1 - beta) comes from the host in double precision: 1.0f - (float)0.999 is off by 1.3e-5.
//   p  = decay * p                          (decay = 1 - lr * wd for AdamW, 1 for Adam)
//   p -= step_size * m / (sqrt(v) * inv_sqrt_bc2 + eps)
// with step_size = lr / (1 - beta1^t) and inv_sqrt_bc2 = 1 / sqrt(1 - beta2^t) from the host.
// The stored gradient is left as it is (the clip factor is applied on the fly).
__kernel void adam_step(const uint n, TENSOR(float, p), CTENSOR(float, grad), TENSOR(float, m),
                        TENSOR(float, v), CTENSOR(float, clip), const float beta1,
                        const float one_minus_beta1, const float beta2,
                        const float one_minus_beta2, const float eps, const float step_size,
                        const float inv_sqrt_bc2, const float l2, const float decay) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const float w = AT(p)[i];
  const float g = AT(grad)[i] * AT(clip)[0] + l2 * w;
  const float mi = beta1 * AT(m)[i] + one_minus_beta1 * g;
  const float vi = beta2 * AT(v)[i] + one_minus_beta2 * g * g;
  AT(m)[i] = mi;
  AT(v)[i] = vi;
  AT(p)[i] = decay * w - step_size * mi / (sqrt(vi) * inv_sqrt_bc2 + eps);
}

// The NaN/Inf flag: flag[0] = step the first time loss[0] (or norm[0], when has_norm) is NaN or
// Inf (flag[0] < 0: nothing bad yet); flag[1] = the step last checked; report[0..1] = the loss
// and norm checked (so the host reads flag and loss together in one transfer).
__kernel void nonfinite_check(const int step, CTENSOR(float, loss), const int has_norm,
                              CTENSOR(float, norm), TENSOR(int, flag), TENSOR(float, report)) {
  if (get_global_id(0) != 0) return;
  const float l = AT(loss)[0];
  const float g = has_norm ? AT(norm)[0] : 0.0f;
  AT(report)[0] = l;
  AT(report)[1] = g;
  AT(flag)[1] = step;
  if (AT(flag)[0] < 0 && (!isfinite(l) || !isfinite(g))) AT(flag)[0] = step;
}

// Clears the flag: no bad step, nothing checked yet.
__kernel void nonfinite_reset(TENSOR(int, flag), TENSOR(float, report)) {
  if (get_global_id(0) != 0) return;
  AT(flag)[0] = -1;
  AT(flag)[1] = -1;
  AT(report)[0] = 0.0f;
  AT(report)[1] = 0.0f;
}
