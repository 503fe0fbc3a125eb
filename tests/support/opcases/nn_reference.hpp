// Double-precision host references of the nn ops (docs/ops.md), shared by their op cases and
// by the finite-difference gradient checks in tests/, so both check against the same
// definition. Masks follow the kernels: lengths are clamped to [0, n].
#pragma once
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/rng.hpp"

namespace momp::nn_ref {

inline size_t clamp_len(int32_t len, size_t n) { return len <= 0 ? 0 : ((size_t)len > n ? n : (size_t)len); }

/// softmax / log_softmax over rows of `cols`; row r keeps clamp(lengths[r / rpl]) columns when
/// rpl > 0; excluded entries are 0.
inline std::vector<double> softmax(const std::vector<double>& x, size_t rows, size_t cols, bool log_out,
                                   const std::vector<int32_t>& lengths = {}, size_t rpl = 0) {
  std::vector<double> y(rows * cols, 0.0);
  for (size_t r = 0; r < rows; ++r) {
    const double* xr = &x[r * cols];
    size_t n = rpl ? clamp_len(lengths[r / rpl], cols) : cols;
    if (n == 0) continue;
    double m = xr[0];
    for (size_t c = 1; c < n; ++c) m = std::max(m, xr[c]);
    double s = 0;
    for (size_t c = 0; c < n; ++c) s += std::exp(xr[c] - m);
    for (size_t c = 0; c < n; ++c)
      y[r * cols + c] = log_out ? xr[c] - m - std::log(s) : std::exp(xr[c] - m) / s;
  }
  return y;
}

/// Layer norm over rows of `cols` (biased variance); mean / rstd per row when asked.
inline std::vector<double> layer_norm(const std::vector<double>& x, const std::vector<double>& gain,
                                      const std::vector<double>& bias, size_t rows, size_t cols, double eps,
                                      std::vector<double>* mean = nullptr,
                                      std::vector<double>* rstd = nullptr) {
  std::vector<double> y(rows * cols);
  if (mean) mean->assign(rows, 0.0);
  if (rstd) rstd->assign(rows, 0.0);
  for (size_t r = 0; r < rows; ++r) {
    double m = 0, v = 0;
    for (size_t c = 0; c < cols; ++c) m += x[r * cols + c];
    m /= (double)cols;
    for (size_t c = 0; c < cols; ++c) v += (x[r * cols + c] - m) * (x[r * cols + c] - m);
    v /= (double)cols;
    double rs = 1.0 / std::sqrt(v + eps);
    for (size_t c = 0; c < cols; ++c) y[r * cols + c] = (x[r * cols + c] - m) * rs * gain[c] + bias[c];
    if (mean) (*mean)[r] = m;
    if (rstd) (*rstd)[r] = rs;
  }
  return y;
}

/// y[n, :] = table[ids[n], :], or 0 for ids outside [0, vocab).
inline std::vector<double> embedding(const std::vector<int32_t>& ids, const std::vector<double>& table,
                                     size_t vocab, size_t dim) {
  std::vector<double> y(ids.size() * dim, 0.0);
  for (size_t n = 0; n < ids.size(); ++n)
    if (ids[n] >= 0 && (size_t)ids[n] < vocab)
      for (size_t c = 0; c < dim; ++c) y[n * dim + c] = table[(size_t)ids[n] * dim + c];
  return y;
}

inline double gelu(double x, bool tanh_form = false) {
  if (tanh_form) return 0.5 * x * (1.0 + std::tanh(std::sqrt(2.0 / M_PI) * (x + 0.044715 * x * x * x)));
  return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0)));
}
inline double softsign(double x) { return x / (1.0 + std::fabs(x)); }

/// The standard normal value of element i for key (seed, step, op): Box-Muller on the Philox
/// uniforms of block i / 4, (u0, u1) -> elements 0, 1 and (u2, u3) -> elements 2, 3.
inline double normal_at(uint64_t seed, uint64_t step, uint32_t op, uint32_t i) {
  uint32_t block = i >> 2, k = i & 3u;
  auto r = philox4x32_10({block, op, (uint32_t)step, (uint32_t)(step >> 32)},
                         {(uint32_t)seed, (uint32_t)(seed >> 32)});
  double ua = uniform_from_bits(r[k < 2 ? 0 : 2]), ub = uniform_from_bits(r[k < 2 ? 1 : 3]);
  double rad = std::sqrt(-2.0 * std::log(ua)), ang = 2.0 * M_PI * ub;
  return (k & 1u) ? rad * std::sin(ang) : rad * std::cos(ang);
}

/// Whether dropout keeps element i: its Philox uniform u in (0, 1] is > p.
inline bool dropout_keep(uint64_t seed, uint64_t step, uint32_t op, uint32_t i, float p) {
  return uniform_from_bits(random_at(seed, step, op, i)) > p;
}

/// Masked batch norm of x [B, T, C] in training mode: statistics over frames t < len[b]
/// (biased variance for normalisation), padded frames pass through unchanged. Returns y and
/// fills the batch mean, biased variance and the valid-frame count.
inline std::vector<double> batch_norm_train(const std::vector<double>& x, const std::vector<int32_t>& len,
                                            const std::vector<double>& gain, const std::vector<double>& bias,
                                            size_t B, size_t T, size_t C, double eps,
                                            std::vector<double>* mean_out = nullptr,
                                            std::vector<double>* var_out = nullptr,
                                            size_t* count_out = nullptr) {
  std::vector<double> mean(C, 0.0), var(C, 0.0), y = x;
  size_t N = 0;
  for (size_t b = 0; b < B; ++b) N += clamp_len(len[b], T);
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < clamp_len(len[b], T); ++t)
      for (size_t c = 0; c < C; ++c) mean[c] += x[(b * T + t) * C + c];
  for (auto& m : mean) m = N ? m / (double)N : 0.0;
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < clamp_len(len[b], T); ++t)
      for (size_t c = 0; c < C; ++c) {
        double d = x[(b * T + t) * C + c] - mean[c];
        var[c] += d * d;
      }
  for (auto& v : var) v = N ? v / (double)N : 0.0;
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < clamp_len(len[b], T); ++t)
      for (size_t c = 0; c < C; ++c) {
        size_t i = (b * T + t) * C + c;
        y[i] = (x[i] - mean[c]) / std::sqrt(var[c] + eps) * gain[c] + bias[c];
      }
  if (mean_out) *mean_out = mean;
  if (var_out) *var_out = var;
  if (count_out) *count_out = N;
  return y;
}

/// Batch norm in eval mode: every frame normalised with the running statistics.
inline std::vector<double> batch_norm_eval(const std::vector<double>& x, const std::vector<double>& rmean,
                                           const std::vector<double>& rvar, const std::vector<double>& gain,
                                           const std::vector<double>& bias, size_t C, double eps) {
  std::vector<double> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    size_t c = i % C;
    y[i] = (x[i] - rmean[c]) / std::sqrt(rvar[c] + eps) * gain[c] + bias[c];
  }
  return y;
}

/// PT's noise statistic (accumulate_feature_std): per column of row-major [rows, cols], the
/// unbiased std of e = pred - target over all rows, two passes in double.
inline std::vector<double> feature_std(const std::vector<float>& pred, const std::vector<float>& target,
                                       size_t cols) {
  const size_t rows = pred.size() / cols;
  std::vector<double> out(cols);
  for (size_t c = 0; c < cols; ++c) {
    double mean = 0, squares = 0;
    for (size_t n = 0; n < rows; ++n) mean += (double)pred[n * cols + c] - (double)target[n * cols + c];
    mean /= (double)rows;
    for (size_t n = 0; n < rows; ++n) {
      const double d = (double)pred[n * cols + c] - (double)target[n * cols + c] - mean;
      squares += d * d;
    }
    out[c] = std::sqrt(squares / (double)(rows - 1));
  }
  return out;
}

/// grouped_linear (core/ag_moe.hpp): y[r, g, o] = b[g, o] + sum_i w[g, o, i] x[r, (g,) i], x
/// [rows, in] when shared, else [rows, G * in]; y [rows, G * out].
inline std::vector<double> grouped_linear(const std::vector<float>& x, const std::vector<float>& w,
                                          const std::vector<float>& b, size_t rows, size_t G, size_t in,
                                          size_t out, bool shared) {
  const size_t xc = shared ? in : G * in;
  std::vector<double> y(rows * G * out);
  for (size_t r = 0; r < rows; ++r)
    for (size_t g = 0; g < G; ++g)
      for (size_t o = 0; o < out; ++o) {
        double s = b[g * out + o];
        for (size_t i = 0; i < in; ++i)
          s += (double)w[(g * out + o) * in + i] * x[r * xc + (shared ? 0 : g * in) + i];
        y[(r * G + g) * out + o] = s;
      }
  return y;
}

}  // namespace momp::nn_ref
