// Mixture of motion primitives (core/ag_moe.hpp, docs/moe.md): the affine backward of the
// grouped layer norm (its forward is kernels/layer_norm.cl's, groups > 1), the soft blend and hard selection of expert frames with their backwards,
// the per-frame expert choice (Philox sample or argmax), the uniform share of the blend weights,
// logit masking, and the balance and variance losses on alpha. Expert outputs are [R, K, F]
// (row r = one frame), alpha [R, K].
// Every reduction runs in a fixed order in one work-item: same bits on every run.
// Tunables: none (the host launches fixed 1-D groups of 64; PER_ITEM is mirrored in ag_moe.cpp).
#include "common.h"
#include "philox.h"

// Elementwise kernels handle PER_ITEM consecutive elements per work-item (one per item made
// PoCL's per-group overhead dominate: 36 ms for 3.9M elements with groups of 64).
#define PER_ITEM 16
#define FOR_ITEMS(i, n)                                                                    \
  for (uint i = get_global_id(0) * PER_ITEM, i##_end = min(i + PER_ITEM, (uint)(n)); i < i##_end; ++i)

// dx = beta * dx + dy * g.
__kernel void affine_backward_x(const uint n, const uint n_cols, CTENSOR(float, dy),
                                CTENSOR(float, g), const float beta, TENSOR(float, dx)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  uint c = base % n_cols;
  for (uint i = base; i < end; ++i) {
    const float v = AT(dy)[i] * AT(g)[c];
    AT(dx)[i] = beta == 0.0f ? v : beta * AT(dx)[i] + v;
    if (++c == n_cols) c = 0;
  }
}

// y[r, f] = sum_k alpha[r, k] * ye[r, k, f] (element i = (r, f)).
__kernel void blend_forward(const uint rows, const uint K, const uint F, CTENSOR(float, ye),
                            CTENSOR(float, alpha), TENSOR(float, y)) {
  const uint n = rows * F, base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  uint r = base / F, f = base % F;  // one division per work-item, then wrapping counters
  for (uint i = base; i < end; ++i) {
    float s = 0.0f;
    for (uint k = 0; k < K; ++k) s += AT(alpha)[r * K + k] * AT(ye)[((ulong)r * K + k) * F + f];
    AT(y)[i] = s;
    if (++f == F) f = 0, ++r;
  }
}

// dye[r, k, f] = beta * dye + alpha[r, k] * dy[r, f] (element i of dye).
__kernel void blend_backward_experts(const uint rows, const uint K, const uint F,
                                     CTENSOR(float, alpha), CTENSOR(float, dy), const float beta,
                                     TENSOR(float, dye)) {
  const uint n = rows * K * F, base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  uint f = base % F, rk = base / F, r = rk / K, k = rk % K;
  for (uint i = base; i < end; ++i) {
    const float v = AT(alpha)[r * K + k] * AT(dy)[(ulong)r * F + f];
    AT(dye)[i] = beta == 0.0f ? v : beta * AT(dye)[i] + v;
    if (++f == F) {
      f = 0;
      if (++k == K) k = 0, ++r;
    }
  }
}

// dalpha[r, k] = beta * dalpha + <ye[r, k, :], dy[r, :]>; one work-item per (r, k).
__kernel void blend_backward_alpha(const uint rows, const uint K, const uint F, CTENSOR(float, ye),
                                   CTENSOR(float, dy), const float beta, TENSOR(float, dalpha)) {
  const uint i = get_global_id(0);
  if (i >= rows * K) return;
  const uint r = i / K;
  float s = 0.0f;
  for (uint f = 0; f < F; ++f) s += AT(ye)[(ulong)i * F + f] * AT(dy)[(ulong)r * F + f];
  AT(dalpha)[i] = beta == 0.0f ? s : beta * AT(dalpha)[i] + s;
}

// y[r, f] = ye[r, choice[r], f].
__kernel void select_forward(const uint rows, const uint K, const uint F, CTENSOR(float, ye),
                             CTENSOR(int, choice), TENSOR(float, y)) {
  const uint n = rows * F, base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  uint r = base / F, f = base % F;
  for (uint i = base; i < end; ++i) {
    AT(y)[i] = AT(ye)[((ulong)r * K + (uint)AT(choice)[r]) * F + f];
    if (++f == F) f = 0, ++r;
  }
}

// dye[r, k, f] = beta * dye + (k == choice[r] ? dy[r, f] : 0).
__kernel void select_backward(const uint rows, const uint K, const uint F, CTENSOR(int, choice),
                              CTENSOR(float, dy), const float beta, TENSOR(float, dye)) {
  const uint n = rows * K * F, base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  uint f = base % F, rk = base / F, r = rk / K, k = rk % K;
  for (uint i = base; i < end; ++i) {
    const float v = (uint)AT(choice)[r] == k ? AT(dy)[(ulong)r * F + f] : 0.0f;
    AT(dye)[i] = beta == 0.0f ? v : beta * AT(dye)[i] + v;
    if (++f == F) {
      f = 0;
      if (++k == K) k = 0, ++r;
    }
  }
}

// The number of experts with masked[k] == 0 (all K when has_mask == 0: `masked` is not read).
inline uint active_experts(const uint K, const int has_mask, __global const int* masked) {
  uint n = K;
  if (has_mask)
    for (uint k = 0; k < K; ++k) n -= masked[k] != 0 ? 1u : 0u;
  return n;
}

// choice[r] ~ p[r] = (1 - eps) alpha[r] + eps / K_active over the unmasked experts (0 on the
// masked ones, whatever their alpha), from element r of the Philox stream (seed, step, op): the
// first unmasked k whose cumulative p reaches u * total, u in (0, 1]. Masked experts are skipped,
// not weighted 0, so none is ever picked (not even by rounding at eps = 1). argmax != 0 takes
// the first largest alpha among the unmasked experts instead. has_mask == 0: no expert masked.
__kernel void choose_expert(const uint rows, const uint K, CTENSOR(float, alpha), const float eps,
                            const int has_mask, CTENSOR(int, masked), const int argmax,
                            const ulong seed, const ulong step, const uint op, TENSOR(int, choice)) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* a = AT(alpha) + (ulong)r * K;
  __global const int* m = AT(masked);
  int pick = -1;
  if (argmax) {
    for (uint k = 0; k < K; ++k)
      if (!(has_mask && m[k]) && (pick < 0 || a[k] > a[pick])) pick = (int)k;
  } else {
    const float share = eps / (float)active_experts(K, has_mask, m);
    float total = 0.0f;
    for (uint k = 0; k < K; ++k)
      if (!(has_mask && m[k])) total += (1.0f - eps) * a[k] + share;
    const float target = momp_uniform(momp_random_at(seed, step, op, r)) * total;
    float c = 0.0f;
    int last = -1;
    for (uint k = 0; k < K; ++k) {
      if (has_mask && m[k]) continue;
      last = (int)k;
      c += (1.0f - eps) * a[k] + share;
      if (c >= target) {
        pick = (int)k;
        break;
      }
    }
    if (pick < 0) pick = last;  // rounding left c below target: the last unmasked expert
  }
  AT(choice)[r] = pick;
}

// Blend weights with the uniform share (element i = (r, k)): y = masked[k] ? 0 :
// (1 - eps) alpha + eps / K_active. has_mask == 0: no expert masked.
__kernel void mix_uniform_forward(const uint n, const uint K, CTENSOR(float, alpha), const float eps,
                                  const int has_mask, CTENSOR(int, masked), TENSOR(float, y)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  __global const int* m = AT(masked);
  const float share = eps / (float)active_experts(K, has_mask, m);
  uint k = base % K;
  for (uint i = base; i < end; ++i) {
    AT(y)[i] = has_mask && m[k] ? 0.0f : (1.0f - eps) * AT(alpha)[i] + share;
    if (++k == K) k = 0;
  }
}

// dalpha = beta * dalpha + (masked[k] ? 0 : (1 - eps) dy).
__kernel void mix_uniform_backward(const uint n, const uint K, CTENSOR(float, dy), const float eps,
                                   const int has_mask, CTENSOR(int, masked), const float beta,
                                   TENSOR(float, dalpha)) {
  const uint base = get_global_id(0) * PER_ITEM;
  if (base >= n) return;
  const uint end = min(base + PER_ITEM, n);
  __global const int* m = AT(masked);
  uint k = base % K;
  for (uint i = base; i < end; ++i) {
    const float v = has_mask && m[k] ? 0.0f : (1.0f - eps) * AT(dy)[i];
    AT(dalpha)[i] = beta == 0.0f ? v : beta * AT(dalpha)[i] + v;
    if (++k == K) k = 0;
  }
}

// y = masked[i % K] ? -1e30 : x (the softmax of a masked logit is then exactly 0).
__kernel void mask_logits(const uint n, const uint K, CTENSOR(float, x), CTENSOR(int, masked),
                          TENSOR(float, y)) {
  FOR_ITEMS(i, n) {
    AT(y)[i] = AT(masked)[i % K] ? -1e30f : AT(x)[i];
  }
}

// Balance and variance losses over the valid frames (t < lengths[b]) of alpha [B, T, K], one
// work-item, fixed order. out[0] = L_B, out[1] = L_V; stats[0..K) = mean alpha per expert,
// stats[K] = N. literal: eq. 9 and 10 as printed (sums over frames, deviation from 1/K).
__kernel void alpha_losses_forward(const uint B, const uint T, const uint K,
                                   CTENSOR(float, alpha), CTENSOR(int, lengths), const int literal,
                                   TENSOR(float, out), TENSOR(float, stats)) {
  if (get_global_id(0) != 0) return;
  const float tau = 1.0f / (float)K;
  float n = 0.0f, lb = 0.0f, lv = 0.0f;
  for (uint k = 0; k < K; ++k) AT(stats)[k] = 0.0f;
  for (uint b = 0; b < B; ++b) {
    const uint len = min((uint)max(AT(lengths)[b], 0), T);
    for (uint t = 0; t < len; ++t) {
      __global const float* a = AT(alpha) + ((ulong)b * T + t) * K;
      float m = 0.0f;
      for (uint k = 0; k < K; ++k) m += a[k];
      m /= (float)K;
      float var = 0.0f, dev = 0.0f;
      for (uint k = 0; k < K; ++k) {
        var += (a[k] - m) * (a[k] - m);
        dev += (a[k] - tau) * (a[k] - tau);
        AT(stats)[k] += a[k];
      }
      lv += var / (float)K;
      lb += dev / (float)K;
      n += 1.0f;
    }
  }
  AT(stats)[K] = n;
  if (literal) {
    AT(out)[0] = lb;
    AT(out)[1] = -lv;
  } else {
    const float inv_n = n > 0.0f ? 1.0f / n : 0.0f;
    float bal = 0.0f;
    for (uint k = 0; k < K; ++k) {
      const float mk = AT(stats)[k] * inv_n;
      AT(stats)[k] = mk;
      bal += (mk - tau) * (mk - tau);
    }
    AT(out)[0] = n > 0.0f ? bal / (float)K : 0.0f;
    AT(out)[1] = -lv * inv_n;
  }
}

// dalpha[b, t, k] = beta * dalpha + dout[0] dL_B/dalpha + dout[1] dL_V/dalpha (0 on padding).
__kernel void alpha_losses_backward(const uint B, const uint T, const uint K,
                                    CTENSOR(float, alpha), CTENSOR(int, lengths), const int literal,
                                    CTENSOR(float, stats), CTENSOR(float, dout), const float beta,
                                    TENSOR(float, dalpha)) {
  const uint i = get_global_id(0);
  if (i >= B * T * K) return;
  const uint k = i % K, bt = i / K, b = bt / T, t = bt % T;
  const float tau = 1.0f / (float)K, n = AT(stats)[K];
  float v = 0.0f;
  if ((int)t < AT(lengths)[b] && n > 0.0f) {
    __global const float* a = AT(alpha) + (ulong)bt * K;
    float m = 0.0f;
    for (uint j = 0; j < K; ++j) m += a[j];
    m /= (float)K;
    const float scale = literal ? 1.0f : 1.0f / n;
    const float db = literal ? 2.0f * tau * (a[k] - tau) : 2.0f * tau * (AT(stats)[k] - tau) / n;
    const float dv = -2.0f * tau * (a[k] - m) * scale;
    v = AT(dout)[0] * db + AT(dout)[1] * dv;
  }
  AT(dalpha)[i] = beta == 0.0f ? v : beta * AT(dalpha)[i] + v;
}
