// Op cases of the loss kernels (core/losses.hpp): cross-entropy forward + backward, and the
// masked regression losses for every kind x mask x normalisation. Each case runs the forward
// and two backwards (beta 0 into NaN sentinels, and beta 0.5 onto a prior gradient of the same
// size; upstream gradient 0.75) against a double reference.
// Test scope: shapes on work-group edges; bench scope: B*T = 32*128 rows over the gloss and
// text vocabularies (1089, 2892) and 151-value frames.
#include <algorithm>
#include <cmath>

#include "core/losses.hpp"
#include "tests/support/opcase.hpp"

namespace momp {
namespace {

constexpr double kF32 = 6e-8;  // float rounding unit (2^-24)
constexpr float kDloss = 0.75f, kBeta = 0.5f;

std::string kv(const char* k, size_t v) { return std::string(k) + "=" + std::to_string(v); }

// ---- cross-entropy ----

class CrossEntropyCase : public OpCase {
 public:
  CrossEntropyCase(size_t rows, size_t vocab, CeReduction red, double ignored, float scale,
                   float smoothing = 0.0f)
      : n_(rows), v_(vocab), red_(red), ignored_(ignored), scale_(scale), smoothing_(smoothing) {}
  std::string params() const override {
    return kv("N", n_) + "," + kv("V", v_) + (red_ == CeReduction::mean ? ",mean" : ",sum") +
           ",ignored=" + std::to_string((int)std::lround(ignored_ * 100)) +
           "%,scale=" + std::to_string(scale_).substr(0, 4) +
           (smoothing_ != 0.0f ? ",smoothing=" + std::to_string(smoothing_).substr(0, 4) : "");
  }
  void setup(Device& d) override {
    HostRng rng(n_ * 7919 + v_ * 31 + (int)red_);
    x_ = rng.uniform_vector(n_ * v_, -3.0, 3.0);
    if (n_ > 1)  // a row of large logits: the max shift must keep exp() finite
      for (size_t c = 0; c < v_; ++c) x_[v_ + c] += 60.0f;
    t_.resize(n_);
    for (size_t r = 0; r < n_; ++r) t_[r] = rng.uniform() < ignored_ ? kIgnore : (int32_t)(rng.next() % v_);
    // Prior gradient of the size of this op's own (~dloss * scale / (count * V)), so the
    // accumulating check sees the new term rather than rounding noise of a large old value.
    d0_ = rng.uniform_vector(n_ * v_, -1.0 / (n_ * v_), 1.0 / (n_ * v_));
    tx_ = Tensor::from_host(d, {n_, v_}, x_);
    tt_ = Tensor::from_host_i32(d, {n_}, t_);
    dloss_ = Tensor::from_host(d, {1}, {kDloss});
    loss_ = GuardedTensor(d, {1});
    dx0_ = GuardedTensor(d, {n_, v_});  // beta 0: the NaN sentinels must never be read
    dx_ = GuardedTensor(d, {n_, v_});
    dx_.tensor().copy_from_host(d0_);
    opt_.ignore_index = kIgnore;
    opt_.reduction = red_;
    opt_.scale = scale_;
    opt_.label_smoothing = smoothing_;
  }
  void run() override {
    CrossEntropySaved s = cross_entropy_forward(tx_, tt_, opt_, loss_);
    cross_entropy_backward(tx_, tt_, s, opt_, dloss_, 0.0f, dx0_);
    cross_entropy_backward(tx_, tt_, s, opt_, dloss_, kBeta, dx_);
  }
  CloseReport check() override {
    std::vector<double> lse(n_), grad(n_ * v_), acc(n_ * v_);
    double sum = 0;
    size_t valid = 0;
    const double e = smoothing_;
    for (size_t r = 0; r < n_; ++r) {
      const float* x = &x_[r * v_];
      double mx = -INFINITY, s = 0, mean = 0;
      for (size_t c = 0; c < v_; ++c) mx = std::max(mx, (double)x[c]);
      for (size_t c = 0; c < v_; ++c) s += std::exp(x[c] - mx), mean += x[c] / (double)v_;
      lse[r] = mx + std::log(s);
      if (t_[r] != kIgnore) {
        sum += lse[r] - (1 - e) * x[t_[r]] - e * mean;
        ++valid;
      }
    }
    const double div = red_ == CeReduction::mean ? (double)valid : 1.0;
    const double f = div == 0 ? 0.0 : scale_ / div;
    const double loss = sum * f;
    for (size_t r = 0; r < n_; ++r)
      for (size_t c = 0; c < v_; ++c) {
        double g = 0;
        if (t_[r] != kIgnore)
          g = kDloss * f *
              (std::exp(x_[r * v_ + c] - lse[r]) - (c == (size_t)t_[r] ? 1.0 - e : 0.0) - e / (double)v_);
        grad[r * v_ + c] = g;
        acc[r * v_ + c] = kBeta * d0_[r * v_ + c] + g;
      }
    // Per row, the float sum of V exps in 8 lanes errs by up to ~V/8 ulps (relative) plus a
    // few ulps of exp/log and of |lse| (the +60 row: lse ~ 66, half an ulp = 4e-6). Softmax
    // values, so the gradient, inherit that as a relative error; the target element's p - 1
    // stays within it for p < 1/2. The loss adds N ulps for the sum over rows.
    const double row_err = 1e-5 + (v_ / 8 + 8) * kF32;
    const double gscale = kDloss * std::fabs(f);
    return merge(
        {require_close(loss_.tensor().to_host(), std::vector<double>{loss}, 1e-6 + 2 * n_ * kF32,
                       std::fabs(f) * valid * row_err, "loss"),
         loss_.check_guards("loss"),
         require_close(dx0_.tensor().to_host(), grad, row_err, 1e-6 * gscale / v_, "dlogits (beta 0)"),
         dx0_.check_guards("dlogits (beta 0)"),
         // The old value is as large as the new term: their errors add.
         require_close(dx_.tensor().to_host(), acc, row_err, 4 * row_err * gscale / v_ + 1e-30,
                       "dlogits (beta 0.5)"),
         dx_.check_guards("dlogits (beta 0.5)")});
  }
  // fwd reads x; the two backwards read x (and dx once) and write dx.
  double bytes() const override { return 4.0 * n_ * v_ * 6; }

 private:
  static constexpr int32_t kIgnore = -1;
  size_t n_, v_;
  CeReduction red_;
  double ignored_;
  float scale_, smoothing_;
  std::vector<float> x_, d0_;
  std::vector<int32_t> t_;
  Tensor tx_, tt_, dloss_;
  GuardedTensor loss_, dx0_, dx_;
  CrossEntropyOptions opt_;
};

std::vector<std::unique_ptr<OpCase>> make_ce(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    const std::vector<std::pair<size_t, size_t>> shapes = {{1, 1},  {7, 31},  {31, 32}, {33, 33},
                                                           {63, 7}, {64, 65}, {65, 64}, {5, 1089}};
    for (auto [n, v] : shapes)
      for (auto red : {CeReduction::mean, CeReduction::sum})
        cases.push_back(
            std::make_unique<CrossEntropyCase>(n, v, red, 0.2, red == CeReduction::sum ? 0.25f : 1.0f));
    cases.push_back(std::make_unique<CrossEntropyCase>(9, 13, CeReduction::mean, 1.0, 1.0f));  // all ignored
    for (auto [n, v] : {std::pair<size_t, size_t>{7, 31}, {33, 65}, {5, 1089}})
      cases.push_back(std::make_unique<CrossEntropyCase>(n, v, CeReduction::sum, 0.2, 0.5f, 0.1f));
  } else {
    for (size_t v : {1089, 2892})
      cases.push_back(std::make_unique<CrossEntropyCase>(32 * 128, v, CeReduction::mean, 0.1, 1.0f));
    cases.push_back(std::make_unique<CrossEntropyCase>(32 * 30, 2892, CeReduction::sum, 0.1, 1.0f / 32));
  }
  return cases;
}

// ---- masked regression ----

class RegLossCase : public OpCase {
 public:
  RegLossCase(size_t b, size_t t, size_t c, RegLossOptions o) : b_(b), t_(t), c_(c), o_(o) {}
  std::string params() const override {
    return kv("B", b_) + "," + kv("T", t_) + "," + kv("C", c_) + "," + name_of(o_.kind) + "," +
           name_of(o_.mask) + "," + name_of(o_.normalisation);
  }
  void setup(Device& d) override {
    HostRng rng(b_ * 1009 + t_ * 37 + c_ + 3 * (int)o_.kind + 5 * (int)o_.mask + 7 * (int)o_.normalisation);
    const size_t n = b_ * t_ * c_;
    p_ = rng.uniform_vector(n);
    y_ = rng.uniform_vector(n);
    len_.resize(b_);
    for (size_t b = 0; b < b_; ++b) len_[b] = (int32_t)(rng.next() % (t_ + 1));
    if (b_ > 0) len_[0] = (int32_t)t_;      // a full sequence
    if (b_ > 1) len_[1] = 0;                // an empty one
    if (b_ > 2) len_[2] = -1;               // out of range below: nothing valid
    if (b_ > 3) len_[3] = (int32_t)t_ + 1;  // out of range above: everything valid
    // PT's padding is zero frames: zero the targets past each length, and a few values inside
    // valid frames too (there the two masks differ).
    for (size_t b = 0; b < b_; ++b)
      for (size_t t = 0; t < t_; ++t)
        for (size_t c = 0; c < c_; ++c) {
          size_t i = (b * t_ + t) * c_ + c;
          if ((int)t >= len_[b] || rng.uniform() < 0.05) y_[i] = 0.0f;
          if (rng.uniform() < 0.02) p_[i] = y_[i];  // d = 0: L1's subgradient 0
        }
    // Prior gradient of the size of this op's own (the pt normalisation makes it ~1e-7).
    d0_ = rng.uniform_vector(n, -grad_size(), grad_size());
    tp_ = Tensor::from_host(d, {b_, t_, c_}, p_);
    ty_ = Tensor::from_host(d, {b_, t_, c_}, y_);
    tl_ = Tensor::from_host_i32(d, {b_}, len_);
    dloss_ = Tensor::from_host(d, {1}, {kDloss});
    loss_ = GuardedTensor(d, {1});
    dp0_ = GuardedTensor(d, {b_, t_, c_});  // beta 0: the NaN sentinels must never be read
    dp_ = GuardedTensor(d, {b_, t_, c_});
    dp_.tensor().copy_from_host(d0_);
  }
  double grad_size() const {
    const double n = double(b_ * t_ * c_);
    return o_.scale * (o_.normalisation == RegNorm::pt           ? 1.0 / (n * b_)
                       : o_.normalisation == RegNorm::valid_mean ? 1.0 / n
                       : o_.normalisation == RegNorm::frame_mean ? double(c_) / n
                                                                 : 1.0);
  }
  void run() override {
    RegLossSaved s = reg_loss_forward(tp_, ty_, tl_, o_, loss_);
    reg_loss_backward(tp_, ty_, tl_, s, o_, dloss_, 0.0f, dp0_);
    reg_loss_backward(tp_, ty_, tl_, s, o_, dloss_, kBeta, dp_);
  }
  bool valid(size_t i) const {
    if (o_.mask == RegMask::nonzero) return y_[i] != 0.0f;
    size_t b = i / (t_ * c_), t = (i / c_) % t_;
    return (long)t < (long)len_[b];
  }
  CloseReport check() override {
    const size_t n = b_ * t_ * c_;
    const bool l1 = o_.kind == RegKind::l1;
    double sse = 0;
    size_t count = 0;
    for (size_t i = 0; i < n; ++i)
      if (valid(i)) {
        double e = (double)p_[i] - y_[i];
        sse += l1 ? std::fabs(e) : e * e;
        ++count;
      }
    double div = 1;
    if (o_.normalisation == RegNorm::pt) div = double(n) * double(b_);
    if (o_.normalisation == RegNorm::valid_mean) div = (double)count;
    if (o_.normalisation == RegNorm::frame_mean) div = (double)count / (double)c_;
    const double f = div == 0 ? 0.0 : o_.scale / div;
    std::vector<double> grad(n), acc(n);
    for (size_t i = 0; i < n; ++i) {
      double g = 0;
      if (valid(i)) {
        double e = (double)p_[i] - y_[i];
        g = kDloss * f * (l1 ? (e > 0 ? 1.0 : (e < 0 ? -1.0 : 0.0)) : 2 * e);
      }
      grad[i] = g;
      acc[i] = kBeta * d0_[i] + g;
    }
    // Float sums of ceil(n / 256) contiguous values per partial, then of the (at most
    // min(n, 256) non-zero) partials: the worst-case relative error is about that many ulps.
    const double rtol = 1e-6 + 2 * ((n + 255) / 256 + std::min<size_t>(n, 256)) * kF32;
    return merge({require_close(loss_.tensor().to_host(), std::vector<double>{sse * f}, rtol,
                                1e-7 * std::fabs(f), "loss"),
                  loss_.check_guards("loss"),
                  // A few roundings per element: the difference, the factor dloss * scale /
                  // divisors (4 products/quotients), the product; exact zeros off the mask.
                  require_close(dp0_.tensor().to_host(), grad, 1e-6, 0, "dpred (beta 0)"),
                  dp0_.check_guards("dpred (beta 0)"),
                  // Old and new terms of similar size: each one's roundings, absolute.
                  require_close(dp_.tensor().to_host(), acc, 1e-6, 1e-6 * grad_size(), "dpred (beta 0.5)"),
                  dp_.check_guards("dpred (beta 0.5)")});
  }
  // fwd reads p, y; the two backwards read p, y (and dp once) and write dp.
  double bytes() const override { return 4.0 * b_ * t_ * c_ * 9; }

 private:
  size_t b_, t_, c_;
  RegLossOptions o_;
  std::vector<float> p_, y_, d0_;
  std::vector<int32_t> len_;
  Tensor tp_, ty_, tl_, dloss_;
  GuardedTensor loss_, dp0_, dp_;
};

std::vector<std::unique_ptr<OpCase>> make_reg(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  auto opts = [](RegKind k, RegMask m, RegNorm n, float scale = 1.0f) {
    RegLossOptions o;
    o.kind = k;
    o.mask = m;
    o.normalisation = n;
    o.scale = scale;
    return o;
  };
  if (scope == CaseScope::test) {
    struct S {
      size_t b, t, c;
    };
    const std::vector<S> full = {{1, 1, 1}, {5, 33, 151}, {4, 65, 7}};
    const std::vector<S> edges = {{2, 7, 31}, {1, 31, 32}, {3, 32, 33}, {6, 63, 1}, {2, 64, 65}};
    for (S s : full)
      for (auto k : {RegKind::mse, RegKind::l1})
        for (auto m : {RegMask::nonzero, RegMask::lengths})
          for (auto n : {RegNorm::pt, RegNorm::valid_mean, RegNorm::frame_mean, RegNorm::sum})
            cases.push_back(std::make_unique<RegLossCase>(s.b, s.t, s.c, opts(k, m, n)));
    int i = 0;
    for (S s : edges) {  // one rotating combination each
      auto k = i % 2 ? RegKind::l1 : RegKind::mse;
      auto m = (i / 2) % 2 ? RegMask::lengths : RegMask::nonzero;
      auto n = (RegNorm)(i % 3);
      cases.push_back(std::make_unique<RegLossCase>(s.b, s.t, s.c, opts(k, m, n, 2.0f)));
      ++i;
    }
  } else {
    cases.push_back(
        std::make_unique<RegLossCase>(32, 128, 151, opts(RegKind::mse, RegMask::nonzero, RegNorm::pt)));
    cases.push_back(std::make_unique<RegLossCase>(32, 128, 151,
                                                  opts(RegKind::l1, RegMask::lengths, RegNorm::valid_mean)));
  }
  return cases;
}

MOMP_REGISTER(OpCaseFamily, "cross_entropy",
              OpCaseFamily{"token cross-entropy (fused log-softmax, ignored index, label smoothing): "
                           "forward + backward",
                           make_ce});
MOMP_REGISTER(OpCaseFamily, "reg_loss",
              OpCaseFamily{"masked MSE / L1 on [B, T, C] (pt, valid_mean, sum): forward + "
                           "backward",
                           make_reg});

}  // namespace
}  // namespace momp
