// Op cases of core/gemm.hpp: "gemm" (every transpose, beta 0 and 0.5, with and without bias),
// "gemm_layer_norm" (a pre-norm Linear in one launch, against the layer norm then the GEMM),
// "gemm_batched" (3-D batches, a shared B, per-batch bias, attention-head strides) and
// "bias_grad". Test scope: sizes on and around the 8 x 32 register block (1, 7, 31, 32, 33, 63,
// 64, 65, 151 ...). Bench scope: the Linear layers of the paper's models at M = 2048 and 4096
// rows (B*T frames), each as its forward (NT) and its two backward GEMMs (NN, TN); the GEMM peer
// is OpenBLAS cblas_sgemm on the same data (tests/support/openblas_peer.hpp).
#include <algorithm>
#include <cmath>

#include "core/gemm.hpp"
#include "core/layer_norm.hpp"
#include "tests/support/opcase.hpp"
#include "tests/support/opcases/nn_case_util.hpp"
#include "tests/support/openblas_peer.hpp"

namespace momp {
namespace {

constexpr double kUnit = 1.0 / 16777216.0;  // float32 unit roundoff 2^-24

std::string flag(bool b) { return b ? "1" : "0"; }

// Element (i, j) of op(X) where X is stored rows x cols with row stride ld.
inline double op_at(const float* x, size_t ld, bool trans, size_t i, size_t j) {
  return trans ? x[j * ld + i] : x[i * ld + j];
}

// Double-precision reference of one output element and the bound on float32 rounding error:
// a K-term float32 dot product is within K*u*sum|a*b| of the exact value (Higham's gamma_K),
// and alpha, beta and the bias add three more roundings of the result.
struct RefValue {
  double value, bound;
};
inline RefValue ref_element(const float* a, size_t lda, bool ta, const float* b, size_t ldb, bool tb,
                            size_t k, size_t i, size_t j, double alpha, double beta, double c0, double bias) {
  double s = 0, mag = 0;
  for (size_t p = 0; p < k; ++p) {
    double prod = op_at(a, lda, ta, i, p) * op_at(b, ldb, tb, p, j);
    s += prod;
    mag += std::fabs(prod);
  }
  double v = alpha * s + beta * c0 + bias;
  double scale = std::fabs(alpha) * mag + std::fabs(beta * c0) + std::fabs(bias);
  return {v, (double)(k + 3) * kUnit * scale};
}

// A reference over `points` (all of C, or a sample when C is large) compared with one tolerance:
// the largest per-element rounding bound of the sample (rtol 0).
CloseReport compare_with_bound(const std::vector<float>& got, const std::vector<RefValue>& ref,
                               const std::string& what) {
  std::vector<double> values(ref.size());
  double atol = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    values[i] = ref[i].value;
    atol = std::max(atol, ref[i].bound);
  }
  // Tolerance: the float32 rounding bound of the worst element (see ref_element); a missing or
  // doubled k term would be off by ~0.1, far above it.
  return require_close(got, values, 0.0, std::max(atol, 1e-30), what);
}

// Output elements to check: every one when the reference is cheap, else 8192 spread ones.
std::vector<size_t> sample_points(size_t count, size_t work_per_point) {
  std::vector<size_t> idx;
  if (count * work_per_point <= (size_t(1) << 25)) {
    idx.resize(count);
    for (size_t i = 0; i < count; ++i) idx[i] = i;
    return idx;
  }
  HostRng rng(count * 31 + work_per_point);
  for (size_t t = 0; t < 8192; ++t) idx.push_back(rng.next() % count);
  idx.push_back(0);
  idx.push_back(count - 1);
  return idx;
}

// ---- gemm ----

class GemmCase : public OpCase {
 public:
  GemmCase(size_t m, size_t n, size_t k, bool ta, bool tb, float beta, bool bias, bool peer)
      : m_(m), n_(n), k_(k), ta_(ta), tb_(tb), beta_(beta), bias_(bias), peer_(peer) {}

  std::string params() const override {
    std::string p = "M=" + std::to_string(m_) + ",N=" + std::to_string(n_) + ",K=" + std::to_string(k_) +
                    ",ta=" + flag(ta_) + ",tb=" + flag(tb_);
    if (beta_ != 0) p += ",beta=0.5";
    if (bias_) p += ",bias=1";
    return p;
  }

  void setup(Device& d) override {
    HostRng rng(m_ * 1000003 + n_ * 1009 + k_ * 7 + (ta_ ? 1 : 0) + (tb_ ? 2 : 0));
    a_ = rng.uniform_vector(m_ * k_);
    b_ = rng.uniform_vector(k_ * n_);
    c0_ = rng.uniform_vector(m_ * n_);
    bias_v_ = rng.uniform_vector(n_);
    ta_t_ = Tensor::from_host(d, ta_ ? Shape{k_, m_} : Shape{m_, k_}, a_);
    tb_t_ = Tensor::from_host(d, tb_ ? Shape{n_, k_} : Shape{k_, n_}, b_);
    if (bias_) bias_t_ = Tensor::from_host(d, {n_}, bias_v_);
    c_ = GuardedTensor(d, {m_, n_});
    if (beta_ != 0) c_.tensor().copy_from_host(c0_);
    if (peer_) peer_c_ = c0_;
  }

  void run() override {
    if (bias_)
      gemm_bias(ta_t_, tb_t_, bias_t_, c_, ta_, tb_, alpha_, beta_);
    else
      gemm(ta_t_, tb_t_, c_, ta_, tb_, alpha_, beta_);
  }

  CloseReport check() override {
    std::vector<float> all = c_.tensor().to_host();
    std::vector<size_t> idx = sample_points(m_ * n_, k_);
    std::vector<float> got;
    std::vector<RefValue> ref;
    const size_t lda = ta_ ? m_ : k_, ldb = tb_ ? k_ : n_;
    for (size_t e : idx) {
      size_t i = e / n_, j = e % n_;
      got.push_back(all[e]);
      ref.push_back(ref_element(a_.data(), lda, ta_, b_.data(), ldb, tb_, k_, i, j, alpha_, beta_,
                                beta_ != 0 ? c0_[e] : 0.0, bias_ ? bias_v_[j] : 0.0));
    }
    return merge({compare_with_bound(got, ref, "C"), c_.check_guards("C")});
  }

  double flops() const override { return 2.0 * m_ * n_ * k_; }
  double bytes() const override { return 4.0 * (m_ * k_ + k_ * n_ + m_ * n_); }
  std::string peer_name() const override { return peer_ ? "openblas" : ""; }
  void run_peer() override {
    openblas::sgemm(ta_, tb_, (int)m_, (int)n_, (int)k_, alpha_, a_.data(), (int)(ta_ ? m_ : k_), b_.data(),
                    (int)(tb_ ? k_ : n_), beta_, peer_c_.data(), (int)n_);
  }

 private:
  size_t m_, n_, k_;
  bool ta_, tb_;
  float alpha_ = 1.0f, beta_;
  bool bias_, peer_;
  std::vector<float> a_, b_, c0_, bias_v_, peer_c_;
  Tensor ta_t_, tb_t_, bias_t_;
  GuardedTensor c_;
};

struct Mnk {
  size_t m, n, k;
};

// Each test size in each position, non-multiples of the 8 x 32 block, and exact multiples (the
// fast path): 1, 7, 31, 32, 33, 63, 64, 65, 151, 93, 1089; K = 0 (C = beta C + bias). The NT
// shapes with M <= 16 test gemm_nt_rows (M = 31, 32, 33 the transposing path).
const std::vector<Mnk> kTestShapes = {
    {1, 1, 1},
    {7, 7, 7},
    {1, 33, 65},
    {33, 1, 31},
    {31, 32, 33},
    {32, 32, 32},
    {64, 64, 64},
    {63, 65, 64},
    {65, 63, 1},
    {151, 65, 7},
    {7, 151, 63},
    {33, 31, 151},
    {16, 96, 24},
    {93, 151, 32},
    {2, 1089, 5},
    {72, 17, 9},
    {8, 16, 0},
    // long reductions: the k-blocked variant for trans_a (K >= 1024), with k-block remainders
    {33, 65, 1100},
    {7, 40, 1031},
    // op(A) = A, op(B) = B^T up to 16 rows is gemm_nt_rows (8-row blocks, 32-float steps of
    // k): a partial second block, two full blocks with a k tail
    {9, 20, 17},
    {16, 5, 100}};

std::vector<std::unique_ptr<OpCase>> make_gemm(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    for (const Mnk& s : kTestShapes)
      for (int t = 0; t < 4; ++t)
        for (float beta : {0.0f, 0.5f})
          cases.push_back(std::make_unique<GemmCase>(s.m, s.n, s.k, t & 1, t & 2, beta,
                                                     s.m % 2 == 1 && beta != 0, false));
    return cases;
  }
  // The Linear layers (in -> out) of the models (docs/model.md, Progressive Transformer
  // architecture and MOMP parameter count): T2P translation d 256 with FF 512 or 1024 and the CTC
  // head, the experts and gating (d 128), PT's d 512, the 151-value pose frames. With PyTorch's
  // weight layout W [out, in] (core/ag_linear.cpp) each runs as y = x W^T (NT), dx = dy W (NN),
  // dW = dy^T x (TN, reducing over the rows).
  const std::vector<std::pair<size_t, size_t>> linears = {
      {151, 256}, {256, 256}, {256, 512}, {512, 256}, {256, 1024}, {1024, 256}, {256, 1089}, {256, 128},
      {128, 128}, {128, 512}, {512, 128}, {128, 151}, {151, 512},  {512, 512},  {512, 151}};
  for (size_t rows : {4096, 2048})
    for (auto [in, out] : linears) {
      cases.push_back(std::make_unique<GemmCase>(rows, out, in, false, true, 0.0f, false, true));
      cases.push_back(std::make_unique<GemmCase>(rows, in, out, false, false, 0.0f, false, true));
      cases.push_back(std::make_unique<GemmCase>(out, in, rows, true, false, 0.0f, false, true));
    }
  return cases;
}

// ---- gemm_batched ----

// Either 3-D tensors through gemm_batched (B optionally shared, bias per batch or shared), or an
// attention-head layout through gemm_strided: Q and K are [b, T, H*dh] and head h of batch i is
// a T x dh column slice, scores are [b, H, T, T] = Q_h K_h^T.
class GemmBatchedCase : public OpCase {
 public:
  enum class Kind { batched, shared_b, heads };
  GemmBatchedCase(Kind kind, size_t batch, size_t m, size_t n, size_t k, bool ta, bool tb, float beta,
                  int bias, size_t heads = 1)
      : kind_(kind),
        batch_(batch),
        heads_(heads),
        m_(m),
        n_(n),
        k_(k),
        ta_(ta),
        tb_(tb),
        beta_(beta),
        bias_(bias) {}

  std::string params() const override {
    std::string p = std::string(kind_ == Kind::heads      ? "heads"
                                : kind_ == Kind::shared_b ? "shared_b"
                                                          : "batched") +
                    ",batch=" + std::to_string(batch_);
    if (kind_ == Kind::heads)
      p += ",H=" + std::to_string(heads_) + ",T=" + std::to_string(m_) + ",dh=" + std::to_string(k_);
    else
      p += ",M=" + std::to_string(m_) + ",N=" + std::to_string(n_) + ",K=" + std::to_string(k_) +
           ",ta=" + flag(ta_) + ",tb=" + flag(tb_);
    if (beta_ != 0) p += ",beta=0.5";
    if (bias_) p += bias_ == 1 ? ",bias=shared" : ",bias=per_batch";
    return p;
  }

  void setup(Device& d) override {
    HostRng rng(batch_ * 7919 + m_ * 131 + n_ * 17 + k_ + (int)kind_ * 3 + (ta_ ? 1 : 0) + (tb_ ? 2 : 0));
    if (kind_ == Kind::heads) {
      // Q, K: [batch, T, H*dh]; C: [batch, H, T, T].
      const size_t width = heads_ * k_;
      a_ = rng.uniform_vector(batch_ * m_ * width);
      b_ = rng.uniform_vector(batch_ * n_ * width);
      c0_ = rng.uniform_vector(batch_ * heads_ * m_ * n_);
      ta_t_ = Tensor::from_host(d, {batch_, m_, width}, a_);
      tb_t_ = Tensor::from_host(d, {batch_, n_, width}, b_);
      c_ = GuardedTensor(d, {batch_, heads_, m_, n_});
    } else {
      const size_t nb = kind_ == Kind::shared_b ? 1 : batch_;
      a_ = rng.uniform_vector(batch_ * m_ * k_);
      b_ = rng.uniform_vector(nb * k_ * n_);
      c0_ = rng.uniform_vector(batch_ * m_ * n_);
      ta_t_ = Tensor::from_host(d, ta_ ? Shape{batch_, k_, m_} : Shape{batch_, m_, k_}, a_);
      Shape bs = tb_ ? Shape{n_, k_} : Shape{k_, n_};
      if (kind_ == Kind::batched) bs.insert(bs.begin(), batch_);
      tb_t_ = Tensor::from_host(d, bs, b_);
      c_ = GuardedTensor(d, {batch_, m_, n_});
    }
    if (bias_) {
      bias_v_ = rng.uniform_vector(bias_ == 1 ? n_ : batch_ * n_);
      bias_t_ = Tensor::from_host(d, bias_ == 1 ? Shape{n_} : Shape{batch_, n_}, bias_v_);
    }
    if (beta_ != 0) c_.tensor().copy_from_host(c0_);
  }

  void run() override {
    if (kind_ != Kind::heads) {
      gemm_batched(ta_t_, tb_t_, c_, ta_, tb_, 1.0f, beta_, bias_t_);
      return;
    }
    const size_t width = heads_ * k_;
    GemmSpec s;
    s.m = m_;
    s.n = n_;
    s.k = k_;
    s.trans_b = true;
    s.beta = beta_;
    s.batch_outer = batch_;
    s.batch_inner = heads_;
    s.a = GemmOperand{width, m_ * width, k_};
    s.b = GemmOperand{width, n_ * width, k_};
    s.c = GemmOperand{n_, heads_ * m_ * n_, m_ * n_};
    gemm_strided(s, ta_t_, tb_t_, c_, Tensor());
  }

  CloseReport check() override {
    std::vector<float> got = c_.tensor().to_host();
    std::vector<RefValue> ref(got.size());
    const size_t per = heads_ * m_ * n_;
    for (size_t e = 0; e < got.size(); ++e) {
      const size_t z = e / (m_ * n_), i = (e / n_) % m_, j = e % n_;
      const double c0 = beta_ != 0 ? c0_[e] : 0.0;
      if (kind_ == Kind::heads) {
        const size_t bi = e / per, h = (e / (m_ * n_)) % heads_, width = heads_ * k_;
        ref[e] =
            ref_element(a_.data() + bi * m_ * width + h * k_, width, false,
                        b_.data() + bi * n_ * width + h * k_, width, true, k_, i, j, 1.0, beta_, c0, 0.0);
        continue;
      }
      const float* bz = b_.data() + (kind_ == Kind::shared_b ? 0 : z * k_ * n_);
      const double bias = bias_ == 0 ? 0.0 : bias_ == 1 ? bias_v_[j] : bias_v_[z * n_ + j];
      ref[e] = ref_element(a_.data() + z * m_ * k_, ta_ ? m_ : k_, ta_, bz, tb_ ? k_ : n_, tb_, k_, i, j, 1.0,
                           beta_, c0, bias);
    }
    return merge({compare_with_bound(got, ref, "C"), c_.check_guards("C")});
  }

  double flops() const override { return 2.0 * batch_ * heads_ * m_ * n_ * k_; }
  double bytes() const override {
    if (kind_ == Kind::heads) return 4.0 * batch_ * heads_ * (m_ * k_ + n_ * k_ + m_ * n_);
    const size_t nb = kind_ == Kind::shared_b ? 1 : batch_;
    return 4.0 * (batch_ * m_ * k_ + nb * k_ * n_ + batch_ * m_ * n_);
  }

 private:
  Kind kind_;
  size_t batch_, heads_, m_, n_, k_;
  bool ta_, tb_;
  float beta_;
  int bias_;  // 0 none, 1 shared [N], 2 per batch [batch, N]
  std::vector<float> a_, b_, c0_, bias_v_;
  Tensor ta_t_, tb_t_, bias_t_;
  GuardedTensor c_;
};

std::vector<std::unique_ptr<OpCase>> make_gemm_batched(CaseScope scope) {
  using K = GemmBatchedCase::Kind;
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    for (int t = 0; t < 4; ++t)
      for (float beta : {0.0f, 0.5f}) {
        cases.push_back(std::make_unique<GemmBatchedCase>(K::batched, 3, 33, 17, 31, t & 1, t & 2, beta, 2));
        cases.push_back(std::make_unique<GemmBatchedCase>(K::shared_b, 2, 7, 65, 9, t & 1, t & 2, beta, 1));
        cases.push_back(std::make_unique<GemmBatchedCase>(K::batched, 2, 64, 64, 16, t & 1, t & 2, beta, 0));
      }
    cases.push_back(std::make_unique<GemmBatchedCase>(K::heads, 2, 13, 13, 8, false, true, 0.0f, 0, 3));
    cases.push_back(std::make_unique<GemmBatchedCase>(K::heads, 1, 33, 33, 16, false, true, 0.5f, 0, 2));
    return cases;
  }
  // Attention scores of the T2P model (batch 32, 4 heads of 64, ~128 frames) and of the experts
  // (2 heads of 64), and the 8 experts' input Linear 256 -> 128 on 512 frames each.
  cases.push_back(std::make_unique<GemmBatchedCase>(K::heads, 32, 128, 128, 64, false, true, 0.0f, 0, 4));
  cases.push_back(std::make_unique<GemmBatchedCase>(K::heads, 32, 128, 128, 64, false, true, 0.0f, 0, 2));
  cases.push_back(std::make_unique<GemmBatchedCase>(K::batched, 8, 512, 128, 256, false, false, 0.0f, 2));
  return cases;
}

// ---- bias_grad and column_dot ----

// bias_grad: db = beta db + column sums of dy; with_x (column_dot): dg = beta dg + column sums
// of dy * x. One case class: the two share the kernel and its chunked order.
class ColumnSumCase : public OpCase {
 public:
  ColumnSumCase(size_t rows, size_t cols, float beta, bool with_x)
      : rows_(rows), cols_(cols), beta_(beta), with_x_(with_x) {}
  std::string params() const override {
    return "rows=" + std::to_string(rows_) + ",cols=" + std::to_string(cols_) +
           (beta_ != 0 ? ",beta=0.5" : "");
  }
  void setup(Device& d) override {
    HostRng rng(rows_ * 613 + cols_ + (with_x_ ? 7 : 0));
    dy_ = rng.uniform_vector(rows_ * cols_);
    x_ = with_x_ ? rng.uniform_vector(rows_ * cols_) : std::vector<float>(rows_ * cols_, 1.0f);
    db0_ = rng.uniform_vector(cols_);
    dy_t_ = Tensor::from_host(d, {rows_, cols_}, dy_);
    if (with_x_) x_t_ = Tensor::from_host(d, {rows_, cols_}, x_);
    db_ = GuardedTensor(d, {cols_});
    db_.tensor().copy_from_host(db0_);
  }
  void run() override {
    if (with_x_)
      column_dot(dy_t_, x_t_, db_, beta_);
    else
      bias_grad(dy_t_, db_, beta_);
  }
  CloseReport check() override {
    std::vector<double> ref(cols_);
    double mag = 0;
    for (size_t j = 0; j < cols_; ++j) {
      double s = 0, m = 0;
      for (size_t r = 0; r < rows_; ++r) {
        const double v = (double)dy_[r * cols_ + j] * x_[r * cols_ + j];
        s += v;
        m += std::fabs(v);
      }
      ref[j] = s + beta_ * db0_[j];
      mag = std::max(mag, m + std::fabs(beta_ * db0_[j]));
    }
    // Tolerance: a float32 sum of `rows` terms (each product rounded once; in chunks, then the
    // chunk sums) is within (rows + 3) * u * sum|x| of the exact sum.
    const double atol = (rows_ + 3) * kUnit * mag;
    return merge({require_close(db_.tensor().to_host(), ref, 0.0, std::max(atol, 1e-30), "db"),
                  db_.check_guards("db")});
  }
  double bytes() const override { return 4.0 * ((with_x_ ? 2 : 1) * rows_ * cols_ + cols_); }

 private:
  size_t rows_, cols_;
  float beta_;
  bool with_x_;
  std::vector<float> dy_, x_, db0_;
  Tensor dy_t_, x_t_;
  GuardedTensor db_;
};

std::vector<std::unique_ptr<OpCase>> make_column_sums(CaseScope scope, bool with_x) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    for (auto [r, c] : std::vector<std::pair<size_t, size_t>>{
             {1, 1}, {7, 33}, {64, 16}, {65, 151}, {4097, 7}, {300, 1089}, {0, 5}})
      for (float beta : {0.0f, 0.5f}) cases.push_back(std::make_unique<ColumnSumCase>(r, c, beta, with_x));
    return cases;
  }
  // bias_grad: the Linears' widths; column_dot: the grouped layer norms (K x 128 experts).
  for (size_t cols :
       with_x ? std::vector<size_t>{512, 1024, 1280} : std::vector<size_t>{128, 151, 256, 512, 1089})
    cases.push_back(std::make_unique<ColumnSumCase>(with_x ? 3200 : 4096, cols, 0.0f, with_x));
  return cases;
}

// ---- gemm_layer_norm ----

// A pre-norm Linear in a decoding step: y = layer_norm(x) W^T + bias, x [M, K], in one launch
// (GemmLayerNorm: gemm_nt_rows up to 16 rows, the tiled kernel above). Its peer is what the
// launch replaces: the layer norm kernel, then the same GEMM, both timed to their finish, so
// the bench's ratio is the fused launch's speed-up on this device. W is stored [N, K] (tb 1, as
// gemm_nt_rows reads it) or already transposed, [K, N] (tb 0: a decode's frozen weights, which
// the tiled kernel reads, core/gemm.hpp).
class GemmLayerNormCase : public OpCase {
 public:
  GemmLayerNormCase(size_t m, size_t n, size_t k, bool tb) : m_(m), n_(n), k_(k), tb_(tb) {}
  std::string params() const override {
    return "M=" + std::to_string(m_) + ",N=" + std::to_string(n_) + ",K=" + std::to_string(k_) +
           ",tb=" + flag(tb_);
  }
  void setup(Device& d) override {
    HostRng rng(m_ * 7919 + n_ * 31 + k_ + tb_);
    x_ = rng.uniform_vector(m_ * k_, -2.0, 3.0);
    gain_ = rng.uniform_vector(k_, 0.5, 1.5);
    beta_ = rng.uniform_vector(k_);
    w_ = rng.uniform_vector(n_ * k_);
    bias_ = rng.uniform_vector(n_);
    x_t_ = Tensor::from_host(d, {m_, k_}, x_);
    gain_t_ = Tensor::from_host(d, {k_}, gain_);
    beta_t_ = Tensor::from_host(d, {k_}, beta_);
    w_t_ = Tensor::from_host(d, tb_ ? Shape{n_, k_} : Shape{k_, n_}, w_);
    bias_t_ = Tensor::from_host(d, {n_}, bias_);
    y_ = GuardedTensor(d, {m_, n_});
    xn_ = Tensor::empty(d, {m_, k_});
    mean_ = Tensor::empty(d, {m_});
    rstd_ = Tensor::empty(d, {m_});
    peer_y_ = Tensor::empty(d, {m_, n_});
    spec_.m = m_, spec_.n = n_, spec_.k = k_, spec_.trans_b = tb_;
    spec_.a = {k_, 0, 0}, spec_.b = {tb_ ? k_ : n_, 0, 0}, spec_.c = {n_, 0, 0};
  }
  void run() override {
    const GemmLayerNorm ln{gain_t_, beta_t_, 0, 0, kEps};
    gemm_strided(spec_, x_t_, w_t_, y_, bias_t_, Tensor(), &ln);
  }
  CloseReport check() override {
    // The normalised rows of x in double, then their product with W.
    const std::vector<double> xn = nn_ref::layer_norm(nn_cases::to_double(x_), nn_cases::to_double(gain_),
                                                      nn_cases::to_double(beta_), m_, k_, kEps);
    std::vector<double> want(m_ * n_);
    for (size_t i = 0; i < m_; ++i)
      for (size_t j = 0; j < n_; ++j) {
        double sum = bias_[j];
        for (size_t p = 0; p < k_; ++p) sum += xn[i * k_ + p] * (tb_ ? w_[j * k_ + p] : w_[p * n_ + j]);
        want[i * n_ + j] = sum;
      }
    // The normalised rows are O(3) and carry the layer norm's float error (~K ulp, its own op
    // case's 1e-5), which the K-term product sums: 1e-4 relative and absolute covers K = 512.
    return merge({require_close(y_.tensor().to_host(), want, 1e-4, 1e-4, "y"), y_.check_guards("y")});
  }
  double flops() const override { return 2.0 * m_ * n_ * k_; }
  double bytes() const override { return 4.0 * (m_ * k_ + n_ * k_ + m_ * n_); }
  std::string peer_name() const override { return "layer_norm+gemm"; }
  void run_peer() override {
    layer_norm(x_t_, gain_t_, beta_t_, kEps, xn_, mean_, rstd_);
    gemm_strided(spec_, xn_, w_t_, peer_y_, bias_t_);
    x_t_.device().finish();
  }

 private:
  static constexpr float kEps = 1e-5f;
  size_t m_, n_, k_;
  bool tb_;
  GemmSpec spec_;
  std::vector<float> x_, gain_, beta_, w_, bias_;
  Tensor x_t_, gain_t_, beta_t_, w_t_, bias_t_, xn_, mean_, rstd_, peer_y_;
  GuardedTensor y_;
};

std::vector<std::unique_ptr<OpCase>> make_gemm_layer_norm(CaseScope scope) {
  std::vector<std::unique_ptr<OpCase>> cases;
  if (scope == CaseScope::test) {
    // gemm_nt_rows (tb 1 up to 16 rows) and the tiled kernel (tb 0, and tb 1 above 16 rows):
    // one row, a partial row block, rows ending in a shifted block, several work-groups of
    // rows; K with vector tails.
    for (const Mnk& s : std::vector<Mnk>{{1, 20, 37},
                                         {9, 33, 100},
                                         {16, 17, 256},
                                         {17, 20, 37},
                                         {33, 100, 256},
                                         {64, 40, 300},
                                         {100, 65, 129}})
      for (bool tb : {false, true}) cases.push_back(std::make_unique<GemmLayerNormCase>(s.m, s.n, s.k, tb));
    return cases;
  }
  // The pre-norm Linears of a decoding step (in -> out; docs/model.md): T2P's d 256 (q and the
  // cross-attention query, FF 512 and 1024, the experts' input), the experts' and the gating's
  // d 128 (q, FF 512, the pose output), PT's d 512 (q, FF 2048); at batch 32 on frozen weights
  // and at batch 8 through gemm_nt_rows.
  const std::vector<std::pair<size_t, size_t>> linears = {{256, 256}, {256, 512}, {256, 1024}, {128, 128},
                                                          {128, 512}, {128, 151}, {512, 512},  {512, 2048}};
  for (auto [in, out] : linears) {
    cases.push_back(std::make_unique<GemmLayerNormCase>(32, out, in, false));
    cases.push_back(std::make_unique<GemmLayerNormCase>(8, out, in, true));
  }
  return cases;
}

MOMP_REGISTER(OpCaseFamily, "gemm",
              OpCaseFamily{"C = alpha op(A) op(B) + beta C (+ bias), every transpose", make_gemm});
MOMP_REGISTER(OpCaseFamily, "gemm_layer_norm",
              OpCaseFamily{"y = layer_norm(x) W^T + bias in one launch (a decoding step's pre-norm Linear)",
                           make_gemm_layer_norm});
MOMP_REGISTER(OpCaseFamily, "gemm_batched",
              OpCaseFamily{"batched GEMM: 3-D, shared B, per-batch bias, attention heads",
                           make_gemm_batched});
MOMP_REGISTER(OpCaseFamily, "bias_grad",
              OpCaseFamily{"db = sum over rows of dy (Linear bias gradient)",
                           [](CaseScope scope) { return make_column_sums(scope, false); }});
MOMP_REGISTER(OpCaseFamily, "column_dot",
              OpCaseFamily{"dg = sum over rows of dy * x (grouped layer norm gain gradient)",
                           [](CaseScope scope) { return make_column_sums(scope, true); }});

}  // namespace
}  // namespace momp
