// Loss kernels: token cross-entropy over a vocabulary (fused log-softmax, ignored padding index)
// and masked regression losses (MSE / L1 on [B, T, C], mask `target != 0` or frame lengths).
// Every reduction has a fixed order: per-row sums in 8 lanes, or partial sums over contiguous
// chunks, then one work-item adding the partials in index order (no atomics), so the same input
// gives the same bits.
// The loss value stays on the device; loss_final also writes the factor d loss / d (sum) that
// the backward kernels read, so no normalisation ever makes a host round trip.
// Tunables (-D, core/losses.cpp; neither changes any bit of the results):
//   CB  columns of one row per ce_backward work-item (default 256, a multiple of 8)
//   RB  elements per reg_backward work-item (default 256)
// The partial counts are fixed host arguments (the bits depend on them), not tunables.
#include "common.h"

#ifndef CB
#define CB 256
#endif
#ifndef RB
#define RB 256
#endif

// ---- cross-entropy ----

// Row r < rows of logits [rows, vocab]: lse[r] = log sum_v exp(logits[r, v]) (max-shifted),
// row_loss[r] = lse[r] - logits[r, target[r]], row_valid[r] = 1; an ignored row gets 0 and 0.
// With label smoothing e (PyTorch's CrossEntropyLoss(label_smoothing=e): the target is
// (1 - e) one-hot + e / vocab), row_loss = lse - (1 - e) logits[target] - e mean_v logits[v].
// A target outside [0, vocab) that is not ignore_index gives a NaN loss (the NaN flag sees it).
__kernel void ce_rows(const uint rows, const uint vocab, const int ignore_index, const float smoothing,
                      CTENSOR(float, logits), CTENSOR(int, targets), TENSOR(float, lse),
                      TENSOR(float, row_loss), TENSOR(int, row_valid)) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* x = AT(logits) + (ulong)r * vocab;
  const int t = AT(targets)[r];
  // float8 lanes (PoCL maps them to vector exp), combined pairwise: a fixed order.
  const uint nv = vocab / 8;
  float8 m8 = (float8)(-INFINITY);
  for (uint k = 0; k < nv; ++k) m8 = fmax(m8, vload8(k, x));
  float mx = fmax(fmax(fmax(m8.s0, m8.s1), fmax(m8.s2, m8.s3)),
                  fmax(fmax(m8.s4, m8.s5), fmax(m8.s6, m8.s7)));
  for (uint v = nv * 8; v < vocab; ++v) mx = fmax(mx, x[v]);
  float8 s8 = (float8)(0.0f);
  for (uint k = 0; k < nv; ++k) s8 += exp(vload8(k, x) - mx);
  float s = ((s8.s0 + s8.s1) + (s8.s2 + s8.s3)) + ((s8.s4 + s8.s5) + (s8.s6 + s8.s7));
  for (uint v = nv * 8; v < vocab; ++v) s += exp(x[v] - mx);
  const float l = mx + log(s);
  AT(lse)[r] = l;
  if (t == ignore_index) {
    AT(row_loss)[r] = 0.0f;
    AT(row_valid)[r] = 0;
    return;
  }
  AT(row_valid)[r] = 1;
  if (t < 0 || (uint)t >= vocab) {
    AT(row_loss)[r] = NAN;
    return;
  }
  if (smoothing == 0.0f) {
    AT(row_loss)[r] = l - x[t];
    return;
  }
  float8 z8 = (float8)(0.0f);
  for (uint k = 0; k < nv; ++k) z8 += vload8(k, x);
  float z = ((z8.s0 + z8.s1) + (z8.s2 + z8.s3)) + ((z8.s4 + z8.s5) + (z8.s6 + z8.s7));
  for (uint v = nv * 8; v < vocab; ++v) z += x[v];
  AT(row_loss)[r] = l - (1.0f - smoothing) * x[t] - smoothing * (z / (float)vocab);
}

// partial[p] = sum of value[i], count[p] = sum of valid[i] over the contiguous chunk
// [p * chunk, (p + 1) * chunk) ∩ [0, n).
__kernel void masked_partials(const uint n, const uint chunk, const uint parts,
                              CTENSOR(float, value), CTENSOR(int, valid), TENSOR(float, partial),
                              TENSOR(int, count)) {
  const uint p = get_global_id(0);
  if (p >= parts) return;
  const uint begin = min(n, p * chunk), end = min(n, begin + chunk);
  float acc = 0.0f;
  int c = 0;
  for (uint i = begin; i < end; ++i) {
    acc += AT(value)[i];
    c += AT(valid)[i];
  }
  AT(partial)[p] = acc;
  AT(count)[p] = c;
}

// dlogits[r, v] = beta * dlogits + dloss * grad_scale * (softmax(logits[r])[v] - (1 - e) [v ==
// target] - e / vocab) with label smoothing e, 0 for an ignored row. Work-item (k, r) writes columns [k * CB, (k + 1) * CB) of row r with
// float8 loads (CPU-shaped: PoCL runs each item's loop as vector code).
__kernel void ce_backward(const uint rows, const uint vocab, const int ignore_index, const float smoothing,
                          CTENSOR(float, logits), CTENSOR(int, targets), CTENSOR(float, lse),
                          CTENSOR(float, grad_scale), CTENSOR(float, dloss), const float beta,
                          TENSOR(float, dlogits)) {
  const uint k = get_global_id(0), r = get_global_id(1);
  const uint v0 = k * CB;
  if (v0 >= vocab || r >= rows) return;
  const uint v1 = min(vocab, v0 + CB);
  const ulong at = (ulong)r * vocab + v0;
  __global const float* x = AT(logits) + at;
  __global float* dx = AT(dlogits) + at;
  const int t = AT(targets)[r];
  const int ignored = t == ignore_index;
  const float f = ignored ? 0.0f : AT(dloss)[0] * AT(grad_scale)[0];
  const float l = AT(lse)[r];
  const float uniform = smoothing / (float)vocab;
  const uint len = v1 - v0, nv = len / 8;
  for (uint j = 0; j < nv; ++j) {
    float8 p = exp(vload8(j, x) - l);
    if (smoothing != 0.0f) p -= uniform;
    float8 g = ignored ? (float8)(0.0f) : p * f;
    if (beta != 0.0f) g += beta * vload8(j, dx);
    vstore8(g, j, dx);
  }
  for (uint j = nv * 8; j < len; ++j) {
    float p = exp(x[j] - l);
    if (smoothing != 0.0f) p -= uniform;
    const float g = ignored ? 0.0f : p * f;
    dx[j] = beta == 0.0f ? g : beta * dx[j] + g;
  }
  // The one-hot term, after the softmax part so the bits do not depend on CB.
  if (!ignored && t >= (int)v0 && t < (int)v1) dx[t - v0] -= (1.0f - smoothing) * f;
}

// ---- masked regression (MSE / L1) on [B, T, C] ----

// Element (b, t, c) of a [B, T, C] tensor counts when, with mask_mode 0 (PT's RegLoss), its
// target != 0; with mask_mode 1, when t < lengths[b].

// partial[p] = sum of (pred - target)^2 (or |pred - target| when l1) over the valid elements of
// the contiguous chunk [p * chunk, (p + 1) * chunk) ∩ [0, n); count[p] = how many were valid.
// `lengths` is read only when mask_mode is 1 (any buffer may be passed otherwise).
__kernel void reg_partials(const uint n, const uint T, const uint C, const int mask_mode,
                           const int l1, CTENSOR(float, pred), CTENSOR(float, target),
                           CTENSOR(int, lengths), const uint chunk, const uint parts,
                           TENSOR(float, partial), TENSOR(int, count)) {
  const uint p = get_global_id(0);
  if (p >= parts) return;
  const uint begin = min(n, p * chunk), end = min(n, begin + chunk);
  // (b, t, c) of the first element, then stepped along: no division per element.
  uint c = begin % C, t = (begin / C) % T, b = begin / C / T;
  float acc = 0.0f;
  int cnt = 0;
  for (uint i = begin; i < end; ++i) {
    const float y = AT(target)[i];
    const int ok = mask_mode == 0 ? y != 0.0f : (int)t < AT(lengths)[b];
    if (ok) {
      const float d = AT(pred)[i] - y;
      acc += l1 ? fabs(d) : d * d;
      ++cnt;
    }
    if (++c == C) {
      c = 0;
      if (++t == T) {
        t = 0;
        ++b;
      }
    }
  }
  AT(partial)[p] = acc;
  AT(count)[p] = cnt;
}

// dpred[i] = beta * dpred + dloss * grad_scale * (2 (pred - target) or sign(pred - target)) on
// valid elements, 0 elsewhere (sign(0) = 0, as PyTorch). Work-item k writes the contiguous
// elements [k * RB, (k + 1) * RB) (CPU-shaped, no division per element).
__kernel void reg_backward(const uint n, const uint T, const uint C, const int mask_mode,
                           const int l1, CTENSOR(float, pred), CTENSOR(float, target),
                           CTENSOR(int, lengths), CTENSOR(float, grad_scale),
                           CTENSOR(float, dloss), const float beta, TENSOR(float, dpred)) {
  const uint begin = get_global_id(0) * RB;
  if (begin >= n) return;
  const uint end = min(n, begin + RB);
  const float f = AT(dloss)[0] * AT(grad_scale)[0];
  uint c = begin % C, t = (begin / C) % T, b = begin / C / T;
  for (uint i = begin; i < end; ++i) {
    const float y = AT(target)[i];
    const int ok = mask_mode == 0 ? y != 0.0f : (int)t < AT(lengths)[b];
    const float d = AT(pred)[i] - y;
    const float g = ok ? (l1 ? sign(d) : 2.0f * d) * f : 0.0f;
    AT(dpred)[i] = beta == 0.0f ? g : beta * AT(dpred)[i] + g;
    if (++c == C) {
      c = 0;
      if (++t == T) {
        t = 0;
        ++b;
      }
    }
  }
}

// ---- shared final combine ----

// Adds the partials in index order (one work-item) and normalises:
//   divisor = (use_count ? total count : d1) * d2;  loss = scale * sum / divisor
// and grad_scale = scale / divisor (d loss / d sum). A zero divisor (no valid element under a
// mean) gives loss 0 and grad_scale 0. d1 and d2 stay separate so PT's two divisions
// (mean over B*T*C, then / B) happen as PT does them.
__kernel void loss_final(const uint parts, CTENSOR(float, partial), CTENSOR(int, count),
                         const int use_count, const float d1, const float d2, const float scale,
                         TENSOR(float, loss), TENSOR(float, grad_scale)) {
  if (get_global_id(0) != 0) return;
  float acc = 0.0f;
  uint c = 0;
  for (uint p = 0; p < parts; ++p) {
    acc += AT(partial)[p];
    c += (uint)AT(count)[p];
  }
  const float first = use_count ? (float)c : d1;
  if (first == 0.0f) {
    AT(loss)[0] = 0.0f;
    AT(grad_scale)[0] = 0.0f;
    return;
  }
  AT(loss)[0] = scale * (acc / first / d2);
  AT(grad_scale)[0] = scale * (1.0f / first / d2);
}
