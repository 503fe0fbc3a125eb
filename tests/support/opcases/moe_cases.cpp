// Op cases of the mixture ops (core/ag_moe.hpp) against double host references: the grouped
// Linear (shared and per-group input), the grouped layer norm, the blend, the hard selection and
// the blend weights' uniform share (mix_uniform, with and without masked experts).
// The ops allocate their outputs (Var ops), so these cases check values, not guard zones; the
// kernels' bounds are covered by sizes off the 64-wide group. Test scope: small odd sizes;
// bench scope: the experts of docs/model.md, MOMP parameter count (K = 8, B * T = 32 * 120 frames,
// d 128, frame 151).
#include <cmath>

#include "core/ag_moe.hpp"
#include "tests/support/opcases/nn_case_util.hpp"
#include "tests/support/opcases/nn_reference.hpp"

namespace momp {
namespace {

using namespace nn_cases;

class GroupedLinearCase : public OpCase {
 public:
  GroupedLinearCase(size_t G, size_t rows, size_t in, size_t out, bool shared)
      : G_(G), rows_(rows), in_(in), out_(out), shared_(shared) {}
  std::string params() const override {
    return std::string("grouped_linear,") + kv("G", G_) + "," + kv("rows", rows_) + "," + kv("in", in_) +
           "," + kv("out", out_) + (shared_ ? ",shared" : "");
  }
  void setup(Device& d) override {
    device_ = &d;
    HostRng rng(G_ * 7 + rows_ + in_ * 3 + out_ + shared_);
    x_ = rng.uniform_vector(rows_ * (shared_ ? in_ : G_ * in_));
    w_ = rng.uniform_vector(G_ * out_ * in_);
    b_ = rng.uniform_vector(G_ * out_);
    tx_ = Var::constant(Tensor::from_host(d, {rows_, shared_ ? in_ : G_ * in_}, x_));
    tw_ = Var::constant(Tensor::from_host(d, {G_, out_, in_}, w_));
    tb_ = Var::constant(Tensor::from_host(d, {G_, out_}, b_));
  }
  void run() override {
    Tape tape(*device_);
    y_ = grouped_linear(tape, tx_, tw_, &tb_, shared_);
  }
  CloseReport check() override {
    const std::vector<double> ref = nn_ref::grouped_linear(x_, w_, b_, rows_, G_, in_, out_, shared_);
    // Float sums of `in` products of values in [-1, 1]: about sqrt(in) ulps of the magnitude.
    return require_close(y_.value().to_host(), ref, 1e-5, 2e-6 * std::sqrt((double)in_) * 4);
  }
  double flops() const override { return 2.0 * rows_ * G_ * out_ * in_; }
  double bytes() const override { return 4.0 * (x_.size() + w_.size() + rows_ * G_ * out_); }

 private:
  size_t G_, rows_, in_, out_;
  bool shared_;
  Device* device_ = nullptr;
  std::vector<float> x_, w_, b_;
  Var tx_, tw_, tb_, y_;
};

class GroupedLayerNormCase : public OpCase {
 public:
  GroupedLayerNormCase(size_t G, size_t rows, size_t C) : G_(G), rows_(rows), C_(C) {}
  std::string params() const override {
    return "grouped_layer_norm," + kv("G", G_) + "," + kv("rows", rows_) + "," + kv("C", C_);
  }
  void setup(Device& d) override {
    device_ = &d;
    HostRng rng(G_ * 5 + rows_ * 3 + C_);
    x_ = rng.uniform_vector(rows_ * G_ * C_, -2, 2);
    g_ = rng.uniform_vector(G_ * C_, 0.5, 1.5);
    b_ = rng.uniform_vector(G_ * C_);
    tx_ = Var::constant(Tensor::from_host(d, {rows_, G_ * C_}, x_));
    tg_ = Var::constant(Tensor::from_host(d, {G_, C_}, g_));
    tb_ = Var::constant(Tensor::from_host(d, {G_, C_}, b_));
  }
  void run() override {
    Tape tape(*device_);
    y_ = grouped_layer_norm(tape, tx_, tg_, tb_);
  }
  CloseReport check() override {
    std::vector<double> ref(x_.size());
    for (size_t r = 0; r < rows_ * G_; ++r) {
      double m = 0, v = 0;
      for (size_t c = 0; c < C_; ++c) m += x_[r * C_ + c] / (double)C_;
      for (size_t c = 0; c < C_; ++c) v += (x_[r * C_ + c] - m) * (x_[r * C_ + c] - m) / (double)C_;
      for (size_t c = 0; c < C_; ++c) {
        size_t j = (r % G_) * C_ + c;
        ref[r * C_ + c] = (x_[r * C_ + c] - m) / std::sqrt(v + kLayerNormEps) * g_[j] + b_[j];
      }
    }
    return require_close(y_.value().to_host(), ref, 1e-4, 1e-5);  // float mean / variance sums
  }
  double bytes() const override { return 8.0 * x_.size(); }

 private:
  size_t G_, rows_, C_;
  Device* device_ = nullptr;
  std::vector<float> x_, g_, b_;
  Var tx_, tg_, tb_, y_;
};

class MixCase : public OpCase {
 public:
  MixCase(bool select, size_t rows, size_t K, size_t F) : select_(select), rows_(rows), K_(K), F_(F) {}
  std::string params() const override {
    return std::string(select_ ? "moe_select," : "moe_blend,") + kv("rows", rows_) + "," + kv("K", K_) + "," +
           kv("F", F_);
  }
  void setup(Device& d) override {
    device_ = &d;
    HostRng rng(rows_ * 13 + K_ * 3 + F_ + select_);
    ye_ = rng.uniform_vector(rows_ * K_ * F_);
    alpha_ = rng.uniform_vector(rows_ * K_, 0, 1);
    choice_.resize(rows_);
    for (size_t r = 0; r < rows_; ++r) choice_[r] = (int32_t)((r * 7 + 3) % K_);
    tye_ = Var::constant(Tensor::from_host(d, {rows_, K_ * F_}, ye_));
    talpha_ = Var::constant(Tensor::from_host(d, {rows_, K_}, alpha_));
    tchoice_ = Tensor::from_host_i32(d, {rows_}, choice_);
  }
  void run() override {
    Tape tape(*device_);
    y_ = select_ ? moe_select(tape, tye_, tchoice_, F_) : moe_blend(tape, tye_, talpha_, F_);
  }
  CloseReport check() override {
    std::vector<double> ref(rows_ * F_);
    for (size_t r = 0; r < rows_; ++r)
      for (size_t f = 0; f < F_; ++f) {
        double s = 0;
        if (select_)
          s = ye_[(r * K_ + (size_t)choice_[r]) * F_ + f];
        else
          for (size_t k = 0; k < K_; ++k) s += (double)alpha_[r * K_ + k] * ye_[(r * K_ + k) * F_ + f];
        ref[r * F_ + f] = s;
      }
    return require_close(y_.value().to_host(), ref, select_ ? 0.0 : 1e-6,
                         select_ ? 0.0 : 1e-6);  // select copies
  }
  double flops() const override { return select_ ? 0.0 : 2.0 * rows_ * K_ * F_; }
  double bytes() const override { return 4.0 * (ye_.size() + rows_ * (K_ + F_)); }

 private:
  bool select_;
  size_t rows_, K_, F_;
  Device* device_ = nullptr;
  std::vector<float> ye_, alpha_;
  std::vector<int32_t> choice_;
  Var tye_, talpha_, y_;
  Tensor tchoice_;
};

class MixUniformCase : public OpCase {
 public:
  MixUniformCase(size_t rows, size_t K, bool masked) : rows_(rows), K_(K), masked_(masked) {}
  std::string params() const override {
    return "mix_uniform," + kv("rows", rows_) + "," + kv("K", K_) + (masked_ ? ",masked" : "");
  }
  void setup(Device& d) override {
    device_ = &d;
    HostRng rng(rows_ * 11 + K_ + masked_);
    alpha_ = rng.uniform_vector(rows_ * K_, 0, 1);
    mask_.assign(K_, 0);
    if (masked_)
      for (size_t k = 1; k < K_; k += 3) mask_[k] = 1;  // experts 1, 4, 7, ...
    talpha_ = Var::constant(Tensor::from_host(d, {rows_, K_}, alpha_));
    if (masked_) tmask_ = Tensor::from_host_i32(d, {K_}, mask_);
  }
  void run() override {
    Tape tape(*device_);
    y_ = mix_uniform(tape, talpha_, kEps, tmask_);
  }
  CloseReport check() override {
    double active = 0;
    for (int32_t m : mask_) active += m == 0;
    std::vector<double> ref(rows_ * K_);
    for (size_t i = 0; i < ref.size(); ++i)
      ref[i] = mask_[i % K_] ? 0.0 : (1.0 - kEps) * alpha_[i] + kEps / active;
    return require_close(y_.value().to_host(), ref, 1e-6, 1e-7);  // one float multiply-add
  }
  double bytes() const override { return 8.0 * alpha_.size(); }

 private:
  static constexpr float kEps = 0.3f;
  size_t rows_, K_;
  bool masked_;
  Device* device_ = nullptr;
  std::vector<float> alpha_;
  std::vector<int32_t> mask_;
  Var talpha_, y_;
  Tensor tmask_;
};

std::vector<std::unique_ptr<OpCase>> make_moe(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    for (bool shared : {true, false})
      for (size_t rows : {1, 7, 33, 65}) {
        cases.push_back(std::make_unique<GroupedLinearCase>(3, rows, 5, 7, shared));
        cases.push_back(std::make_unique<GroupedLinearCase>(8, rows, 16, 33, shared));
      }
    for (size_t rows : {1, 7, 65}) cases.push_back(std::make_unique<GroupedLayerNormCase>(3, rows, 31));
    for (bool sel : {false, true})
      for (size_t rows : {1, 7, 63, 65}) cases.push_back(std::make_unique<MixCase>(sel, rows, 5, 151));
    for (bool masked : {false, true})
      for (size_t rows : {1, 7, 65, 129}) cases.push_back(std::make_unique<MixUniformCase>(rows, 5, masked));
  } else {
    const size_t rows = 32 * 120;
    cases.push_back(std::make_unique<GroupedLinearCase>(8, rows, 256, 128, true));
    cases.push_back(std::make_unique<GroupedLinearCase>(8, rows, 128, 128, false));
    cases.push_back(std::make_unique<GroupedLinearCase>(8, rows, 128, 151, false));
    cases.push_back(std::make_unique<GroupedLayerNormCase>(8, rows, 128));
    cases.push_back(std::make_unique<MixCase>(false, rows, 8, 151));
    cases.push_back(std::make_unique<MixCase>(true, rows, 8, 151));
    cases.push_back(std::make_unique<MixUniformCase>(rows, 8, true));
  }
  return cases;
}

MOMP_REGISTER(OpCaseFamily, "moe",
              OpCaseFamily{"mixture ops: grouped Linear, grouped layer norm, expert blend and selection, "
                           "uniform share of the blend weights",
                           make_moe});

}  // namespace
}  // namespace momp
