// Op cases of the random ops (core/noise.hpp) against the host Philox mirror (core/rng.hpp):
// raw bits (exact), dropout forward / backward (beta 0 and 0.5) and PT's per-feature Gaussian
// noise; and the noise's statistic (accumulate_feature_std) against its double-precision
// reference. Keys use seeds and steps above 2^32 so both counter words matter. Test scope:
// sizes around the 4-value Philox block, the 64-wide group and the statistic's 64-row
// summation block; bench scope: PT's decoder input (B=32, T=128, 151 features) for the noise
// and the statistic, dropout on 4096 x 256 / 4096 x 1024 activations.
#include <cmath>

#include "core/noise.hpp"
#include "core/rng.hpp"
#include "tests/support/opcases/nn_case_util.hpp"

namespace momp {
namespace {

using namespace nn_cases;

const RngKey kKey{0x123456789abcdefull, (5ull << 32) + 77, 3};

class RandomBitsCase : public OpCase {
 public:
  RandomBitsCase(size_t n, bool one_block) : n_(n), one_block_(one_block) {}
  std::string params() const override {
    return std::string(one_block_ ? "random_bits_one_block," : "random_bits,") + kv("n", n_);
  }
  void setup(Device& d) override { out_ = GuardedTensor(d, {n_}, DType::i32); }
  void run() override { random_bits(kKey, out_, one_block_); }
  CloseReport check() override {
    std::vector<int32_t> got = out_.tensor().to_host_i32();
    CloseReport r;
    for (size_t i = 0; i < n_; ++i) {
      uint32_t want = random_at(kKey.seed, kKey.step, kKey.op, (uint32_t)i);
      if ((uint32_t)got[i] != want) {
        if (r.mismatches++ == 0)
          r.message = "random_bits: [" + std::to_string(i) + "] got " + std::to_string((uint32_t)got[i]) +
                      ", host mirror " + std::to_string(want);
        r.ok = false;
      }
    }
    if (r.ok) r.message = "random_bits: bit-identical to the host mirror";
    return merge({r, out_.check_guards()});
  }
  double bytes() const override { return 4.0 * n_; }

 private:
  size_t n_;
  bool one_block_;
  GuardedTensor out_;
};

class DropoutCase : public OpCase {
 public:
  DropoutCase(bool backward, size_t n, float p, float beta)
      : backward_(backward), n_(n), p_(p), beta_(beta) {}
  std::string params() const override {
    return std::string(backward_ ? "dropout_backward," : "dropout,") + kv("n", n_) +
           ",p=" + std::to_string(p_).substr(0, 4) +
           (backward_ ? ",beta=" + std::to_string(beta_).substr(0, 3) : "");
  }
  void setup(Device& d) override {
    HostRng rng(n_ * 11 + backward_);
    x_ = rng.uniform_vector(n_);
    o0_ = rng.uniform_vector(n_);
    tx_ = Tensor::from_host(d, {n_}, x_);
    out_ = GuardedTensor(d, {n_});
    out_.tensor().copy_from_host(o0_);
  }
  void run() override {
    backward_ ? dropout_backward(tx_, p_, kKey, beta_, out_) : dropout(tx_, p_, kKey, out_);
  }
  CloseReport check() override {
    const float scale = p_ < 1.0f ? 1.0f / (1.0f - p_) : 0.0f;
    std::vector<double> ref(n_);
    for (size_t i = 0; i < n_; ++i) {
      double v =
          nn_ref::dropout_keep(kKey.seed, kKey.step, kKey.op, (uint32_t)i, p_) ? (double)x_[i] * scale : 0.0;
      ref[i] = backward_ ? beta_ * (double)o0_[i] + v : v;
    }
    // One float multiply (and one multiply-add for beta): half an ulp or two.
    return merge({require_close(out_.tensor().to_host(), ref, 3e-7, 1e-7), out_.check_guards()});
  }
  double bytes() const override { return (backward_ ? 12.0 : 8.0) * n_; }

 private:
  bool backward_;
  size_t n_;
  float p_, beta_;
  std::vector<float> x_, o0_;
  Tensor tx_;
  GuardedTensor out_;
};

class FeatureNoiseCase : public OpCase {
 public:
  FeatureNoiseCase(size_t rows, size_t cols, bool zero_last)
      : rows_(rows), cols_(cols), zero_last_(zero_last) {}
  std::string params() const override {
    return "feature_noise," + kv("rows", rows_) + "," + kv("C", cols_) + (zero_last_ ? ",zero_last" : "");
  }
  void setup(Device& d) override {
    HostRng rng(rows_ * 3 + cols_);
    x_ = rng.uniform_vector(rows_ * cols_);
    stds_ = rng.uniform_vector(cols_, 0.0, 0.2);
    tx_ = Tensor::from_host(d, {rows_, cols_}, x_);
    tstds_ = Tensor::from_host(d, {cols_}, stds_);
    out_ = GuardedTensor(d, {rows_, cols_});
  }
  void run() override { add_feature_noise(tx_, tstds_, kRate, zero_last_, kKey, out_); }
  CloseReport check() override {
    std::vector<double> ref(rows_ * cols_);
    for (size_t i = 0; i < ref.size(); ++i) {
      size_t c = i % cols_;
      double z = (zero_last_ && c == cols_ - 1)
                     ? 0.0
                     : nn_ref::normal_at(kKey.seed, kKey.step, kKey.op, (uint32_t)i);
      ref[i] = x_[i] + kRate * z * stds_[c];
    }
    // z from float log / sqrt / cospi (a few ulp each, |z| <= 5.8) differs from the double
    // Box-Muller by ~1e-6 absolute; times rate * std (<= 1) plus the final add.
    return merge({require_close(out_.tensor().to_host(), ref, 1e-6, 2e-6), out_.check_guards()});
  }
  double bytes() const override { return 8.0 * rows_ * cols_; }

 private:
  static constexpr float kRate = 5.0f;  // PT's noise_rate
  size_t rows_, cols_;
  bool zero_last_;
  std::vector<float> x_, stds_;
  Tensor tx_, tstds_;
  GuardedTensor out_;
};

class FeatureStdCase : public OpCase {
 public:
  /// pred [..., C] of `shape`; the error pred - target has mean `offset` per feature, so a
  /// large offset checks the two-pass form against cancellation.
  FeatureStdCase(Shape shape, double offset) : shape_(std::move(shape)), offset_(offset) {}
  std::string params() const override {
    return "feature_std,shape=" + shape_str(shape_) +
           (offset_ != 0 ? ",offset=" + std::to_string((int)offset_) : "");
  }
  void setup(Device& d) override {
    const size_t n = shape_numel(shape_), cols = shape_.back();
    HostRng rng(n * 7 + cols);
    target_ = rng.uniform_vector(n);
    pred_ = rng.uniform_vector(n, -0.3, 0.3);  // per-column scales differ through the mixing below
    for (size_t i = 0; i < n; ++i)
      pred_[i] = float(target_[i] + offset_ + pred_[i] * (1.0 + double(i % cols) / double(cols)));
    acc0_ = rng.uniform_vector(cols, 0.0, 1.0);  // accumulates onto what is there
    tpred_ = Tensor::from_host(d, shape_, pred_);
    ttarget_ = Tensor::from_host(d, shape_, target_);
    acc_ = GuardedTensor(d, {cols});
    acc_.tensor().copy_from_host(acc0_);
  }
  void run() override { accumulate_feature_std(tpred_, ttarget_, acc_); }
  CloseReport check() override {
    std::vector<double> ref = nn_ref::feature_std(pred_, target_, shape_.back());
    for (size_t c = 0; c < ref.size(); ++c) ref[c] += acc0_[c];
    // Float sums over blocks of 64 rows, then over the blocks, plus the final add to acc: at
    // most ~1e-7 absolute measured here (1-2 ulp of acc), also with the offset of 10 that a
    // one-pass E[e^2] - mean^2 would lose to cancellation.
    return merge({require_close(acc_.tensor().to_host(), ref, 2e-6, 1e-7), acc_.check_guards()});
  }
  double bytes() const override { return 16.0 * shape_numel(shape_); }  // both tensors, two passes

 private:
  Shape shape_;
  double offset_;
  std::vector<float> pred_, target_, acc0_;
  Tensor tpred_, ttarget_;
  GuardedTensor acc_;
};

std::vector<std::unique_ptr<OpCase>> make_noise(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    for (size_t n : {1, 2, 3, 4, 5, 7, 31, 32, 33, 63, 64, 65, 257, 1001})
      for (bool one_block : {false, true}) cases.push_back(std::make_unique<RandomBitsCase>(n, one_block));
    for (size_t n : {1, 7, 33, 65, 1001})
      for (float p : {0.0f, 0.1f, 0.5f, 1.0f}) {
        cases.push_back(std::make_unique<DropoutCase>(false, n, p, 0.0f));
        cases.push_back(std::make_unique<DropoutCase>(true, n, p, 0.0f));
        cases.push_back(std::make_unique<DropoutCase>(true, n, p, 0.5f));
      }
    for (size_t cols : {1, 7, 31, 32, 33, 63, 64, 65, 151})
      for (bool zl : {false, true}) cases.push_back(std::make_unique<FeatureNoiseCase>(5, cols, zl));
    cases.push_back(std::make_unique<FeatureNoiseCase>(33, 151, true));
    // Rows around the 64-row summation block, columns around the 64-wide group, N = 2.
    for (const Shape& shape : std::vector<Shape>{
             {2, 1}, {2, 151}, {3, 7}, {63, 33}, {64, 64}, {65, 65}, {3, 43, 151}, {2, 2, 1, 31}})
      cases.push_back(std::make_unique<FeatureStdCase>(shape, 0.0));
    cases.push_back(std::make_unique<FeatureStdCase>(Shape{4, 50, 151}, 10.0));
  } else {
    cases.push_back(std::make_unique<RandomBitsCase>(4096 * 256, false));
    cases.push_back(std::make_unique<RandomBitsCase>(4096 * 256, true));
    for (size_t n : {4096 * 256, 4096 * 1024}) {
      cases.push_back(std::make_unique<DropoutCase>(false, n, 0.1f, 0.0f));
      cases.push_back(std::make_unique<DropoutCase>(true, n, 0.1f, 0.0f));
    }
    cases.push_back(std::make_unique<FeatureNoiseCase>(32 * 128, 151, true));
    cases.push_back(std::make_unique<FeatureStdCase>(Shape{32, 128, 151}, 0.0));  // one PT batch
  }
  return cases;
}

MOMP_REGISTER(OpCaseFamily, "noise",
              OpCaseFamily{"Philox bits, inverted dropout (forward, backward), per-feature Gaussian noise",
                           make_noise});

}  // namespace
}  // namespace momp
