// GEMM, batched GEMM and the bias gradient (core/gemm.hpp): the op-case families at test scope,
// bad arguments, determinism, and a finite-difference check of the Linear backward.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/gemm.hpp"
#include "core/layer_norm.hpp"
#include "tests/opcase_test.hpp"

using namespace momp;

MOMP_OPCASE_TEST("gemm")
MOMP_OPCASE_TEST("gemm_layer_norm")
MOMP_OPCASE_TEST("gemm_batched")
MOMP_OPCASE_TEST("bias_grad")
MOMP_OPCASE_TEST("column_dot")

namespace {

Tensor filled(Device& d, const Shape& s, uint64_t seed) {
  HostRng rng(seed);
  return Tensor::from_host(d, s, rng.uniform_vector(shape_numel(s)));
}

// Runs f, requires a ShapeError whose message contains every one of `parts`.
template <class F>
void require_shape_error(F f, std::initializer_list<const char*> parts) {
  try {
    f();
  } catch (const ShapeError& e) {
    std::string msg = e.what();
    INFO("message: " << msg);
    for (const char* p : parts) CHECK(msg.find(p) != std::string::npos);
    return;
  }
  FAIL("no ShapeError thrown");
}

}  // namespace

TEST_CASE("gemm rejects shapes that do not fit, naming them", "[gemm]") {
  Device& d = test::test_device();
  Tensor a = filled(d, {3, 4}, 1), b = filled(d, {5, 6}, 2), c = Tensor::empty(d, {3, 6});
  require_shape_error([&] { gemm(a, b, c, false, false); }, {"[3, 4]", "[5, 6]", "[3, 6]", "inner"});
  Tensor b4 = filled(d, {4, 6}, 3), c_bad = Tensor::empty(d, {3, 5});
  require_shape_error([&] { gemm(a, b4, c_bad, false, false); }, {"[3, 5]", "C must be [3, 6]"});
  require_shape_error([&] { gemm(a, b4, c, true, false); }, {"[3, 4]^T"});
  Tensor v = filled(d, {4}, 4);
  require_shape_error([&] { gemm(v, b4, c, false, false); }, {"2-D"});
  Tensor bias_bad = filled(d, {5}, 5);
  require_shape_error([&] { gemm_bias(a, b4, bias_bad, c, false, false); }, {"bias [5]", "[6]"});

  Tensor a3 = filled(d, {2, 3, 4}, 6), b3 = filled(d, {3, 4, 6}, 7), c3 = Tensor::empty(d, {2, 3, 6});
  require_shape_error([&] { gemm_batched(a3, b3, c3, false, false); }, {"[2, 3, 4]", "[3, 4, 6]", "batch"});
  Tensor bias3 = filled(d, {3, 6}, 8), b2 = filled(d, {4, 6}, 9);
  require_shape_error([&] { gemm_batched(a3, b2, c3, false, false, 1.0f, 0.0f, bias3); },
                      {"bias [3, 6]", "[2, 6]"});

  // A strided spec that reaches past its tensor.
  GemmSpec s;
  s.m = 3;
  s.n = 6;
  s.k = 4;
  s.batch_outer = 2;
  s.a = GemmOperand{4, 12, 0};
  s.b = GemmOperand{6, 0, 0};
  s.c = GemmOperand{6, 18, 0};
  require_shape_error([&] { gemm_strided(s, a, b4, c3); }, {"A [3, 4]", "needs 24 elements", "has 12"});
  s.a.ld = 3;
  require_shape_error([&] { gemm_strided(s, a3, b4, c3); }, {"row stride 3 < 4"});

  Tensor dy = filled(d, {5, 7}, 10), db_bad = Tensor::empty(d, {6});
  require_shape_error([&] { bias_grad(dy, db_bad); }, {"[5, 7]", "[6]"});
}

TEST_CASE("gemm and bias_grad give the same bits on every run", "[gemm]") {
  Device& d = test::test_device();
  Tensor a = filled(d, {65, 151}, 11), b = filled(d, {151, 33}, 12), bias = filled(d, {33}, 13);
  Tensor c1 = Tensor::empty(d, {65, 33}), c2 = Tensor::empty(d, {65, 33});
  gemm_bias(a, b, bias, c1, false, false);
  gemm_bias(a, b, bias, c2, false, false);
  std::vector<float> x1 = c1.to_host(), x2 = c2.to_host();
  CHECK(std::memcmp(x1.data(), x2.data(), x1.size() * 4) == 0);

  Tensor dy = filled(d, {5000, 33}, 14), g1 = Tensor::empty(d, {33}), g2 = Tensor::empty(d, {33});
  bias_grad(dy, g1);
  bias_grad(dy, g2);
  std::vector<float> y1 = g1.to_host(), y2 = g2.to_host();
  CHECK(std::memcmp(y1.data(), y2.data(), y1.size() * 4) == 0);
}

// A Linear y = x W + b (x [M, K], W [K, N]) with loss L = sum(G * y): its backward is
// dx = G W^T (NT), dW = x^T G (TN), db = column sums of G. Each is compared with central
// differences of L computed in double on the host.
TEST_CASE("Linear backward through gemm and bias_grad matches finite differences", "[gemm]") {
  Device& d = test::test_device();
  const size_t M = 9, K = 7, N = 6;
  HostRng rng(2024);
  std::vector<float> x = rng.uniform_vector(M * K), w = rng.uniform_vector(K * N), b = rng.uniform_vector(N),
                     g = rng.uniform_vector(M * N);
  Tensor tx = Tensor::from_host(d, {M, K}, x), tw = Tensor::from_host(d, {K, N}, w),
         tg = Tensor::from_host(d, {M, N}, g);
  Tensor dx = Tensor::empty(d, {M, K}), dw = Tensor::empty(d, {K, N}), db = Tensor::empty(d, {N});
  gemm(tg, tw, dx, false, true);
  gemm(tx, tg, dw, true, false);
  bias_grad(tg, db);

  auto to_double = [](const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); };
  // L(x, W, b) in double; one of the three is replaced by the perturbed vector p.
  auto loss = [&](const std::vector<double>* px, const std::vector<double>* pw,
                  const std::vector<double>* pb) {
    double l = 0;
    for (size_t i = 0; i < M; ++i)
      for (size_t j = 0; j < N; ++j) {
        double y = pb ? (*pb)[j] : b[j];
        for (size_t k = 0; k < K; ++k)
          y += (px ? (*px)[i * K + k] : x[i * K + k]) * (pw ? (*pw)[k * N + j] : w[k * N + j]);
        l += g[i * N + j] * y;
      }
    return l;
  };
  // L is linear in each argument, so the 4-point stencil is exact up to double rounding;
  // the analytic gradients carry float32 rounding of K- or M-term sums of values in [-1, 1].
  const double eps = 1e-3, rtol = 1e-5, atol = 1e-5;
  CloseReport rx = check_gradient(
      dx.to_host(), [&](const std::vector<double>& p) { return loss(&p, nullptr, nullptr); }, to_double(x),
      eps, 40, rtol, atol, "dx");
  CloseReport rw = check_gradient(
      dw.to_host(), [&](const std::vector<double>& p) { return loss(nullptr, &p, nullptr); }, to_double(w),
      eps, 40, rtol, atol, "dW");
  CloseReport rb = check_gradient(
      db.to_host(), [&](const std::vector<double>& p) { return loss(nullptr, nullptr, &p); }, to_double(b),
      eps, 40, rtol, atol, "db");
  INFO(rx.message << "\n" << rw.message << "\n" << rb.message);
  CHECK(rx.ok);
  CHECK(rw.ok);
  CHECK(rb.ok);
}

// A decode's frozen weights: the first GEMM on more than 16 rows transposes a held weight into
// k-panels, the later ones reuse that copy (one launch, the same bits); an operand it does not
// hold is transposed every time, and a weight changed after the scope ends is read afresh.
// N = 37 leaves the last panel partly zeros and its column block partly stored.
TEST_CASE("FrozenWeights transposes a held weight once per scope", "[gemm]") {
  Device& d = test::test_device();
  const size_t M = 40, K = 64, N = GENERATE(48, 37);
  Tensor a = filled(d, {M, K}, 21), w = filled(d, {N, K}, 22), other = filled(d, {N, K}, 23);
  auto host_nt = [&](const Tensor& x, const Tensor& b) {  // x b^T in double
    std::vector<float> xh = x.to_host(), bh = b.to_host(), c(M * N);
    for (size_t i = 0; i < M; ++i)
      for (size_t j = 0; j < N; ++j) {
        double s = 0;
        for (size_t k = 0; k < K; ++k) s += (double)xh[i * K + k] * bh[j * K + k];
        c[i * N + j] = (float)s;
      }
    return c;
  };
  auto launches_of = [&](const Tensor& b, const Tensor& c) {
    const uint64_t before = d.counters().launches;
    gemm(a, b, c, false, true);
    return d.counters().launches - before;
  };
  auto require_near = [&](const std::vector<float>& got, const std::vector<float>& want) {
    REQUIRE(got.size() == want.size());
    for (size_t i = 0; i < got.size(); ++i)
      REQUIRE(std::fabs(got[i] - want[i]) <= 1e-4f * (1 + std::fabs(want[i])));
  };

  Tensor plain = Tensor::empty(d, {M, N}), c1 = Tensor::empty(d, {M, N}), c2 = Tensor::empty(d, {M, N});
  CHECK(launches_of(w, plain) == 2);  // transpose + gemm
  {
    FrozenWeights frozen(d, {w.storage()});
    CHECK(d.frozen_weights() == &frozen);
    CHECK_THROWS_WITH(FrozenWeights(d, {w.storage()}), Catch::Contains("one decode at a time"));
    CHECK(launches_of(w, c1) == 2);
    CHECK(launches_of(w, c2) == 1);  // the kept copy
    // The panels are the GEMM's column blocks (16 floats times the tuning's NV that N fills),
    // padded with zeros.
    const size_t nr = 16 * std::max<size_t>(1, std::min<size_t>(d.info().tuning.gemm.nv, N / 16));
    CHECK(frozen.bytes() == (N + nr - 1) / nr * nr * K * 4);
    CHECK(launches_of(other, Tensor::empty(d, {M, N})) == 2);
    CHECK(launches_of(other, Tensor::empty(d, {M, N})) == 2);
  }
  CHECK(d.frozen_weights() == nullptr);
  const std::vector<float> p = plain.to_host(), x1 = c1.to_host(), x2 = c2.to_host();
  CHECK(std::memcmp(p.data(), x1.data(), p.size() * 4) == 0);
  CHECK(std::memcmp(p.data(), x2.data(), p.size() * 4) == 0);
  require_near(p, host_nt(a, w));

  // After the scope the weight may change: the next GEMM reads the new values.
  w.copy_from_host(other.to_host());
  Tensor after = Tensor::empty(d, {M, N});
  gemm(a, w, after, false, true);
  require_near(after.to_host(), host_nt(a, other));
}

// A decoding step's pre-norm Linear in one launch (GemmLayerNorm): per group g of G, rows of x
// [M, G * K] normalised with gain/bias [G, K], times w_g [N, K]^T, plus bias and a residual.
// Against a host reference in double, and bit for bit against the layer norm kernel then the
// same GEMM, at rows that fill one row block, several, and a K with tails of 8 and 32; above 16
// rows (the tiled kernel, as a decoding step at batch 32) with rows that fill their register
// blocks and rows that end in a shifted one, the launch's work-groups several.
TEST_CASE("gemm with a fused layer norm equals layer_norm then gemm bit for bit", "[gemm]") {
  Device& d = test::test_device();
  struct Shape3 {
    size_t m, k, n, groups;
  };
  for (const Shape3 sh : {Shape3{1, 128, 37, 1}, Shape3{7, 37, 20, 3}, Shape3{16, 300, 5, 2},
                          Shape3{48, 256, 100, 1}, Shape3{33, 37, 20, 3}, Shape3{61, 300, 70, 2}}) {
    const size_t M = sh.m, K = sh.k, N = sh.n, G = sh.groups;
    INFO("M=" << M << " K=" << K << " N=" << N << " G=" << G);
    HostRng rng(M * 1000 + K);
    std::vector<float> x = rng.uniform_vector(M * G * K, -2.0, 3.0),
                       gain = rng.uniform_vector(G * K, 0.5, 1.5), beta = rng.uniform_vector(G * K),
                       w = rng.uniform_vector(G * N * K), bias = rng.uniform_vector(G * N),
                       res = rng.uniform_vector(M * G * N);
    const float eps = 1e-6f;
    Tensor xt = Tensor::from_host(d, {M, G * K}, x), gt = Tensor::from_host(d, {G, K}, gain),
           bt = Tensor::from_host(d, {G, K}, beta), wt = Tensor::from_host(d, {G, N, K}, w),
           biast = Tensor::from_host(d, {G, N}, bias), rt = Tensor::from_host(d, {M, G * N}, res);
    GemmSpec s;  // group g: x[:, g] [M, K] times w[g]^T into y[:, g]
    s.m = M, s.n = N, s.k = K, s.trans_b = true, s.batch_outer = G, s.beta = 1.0f;
    s.a = {G * K, K, 0};
    s.b = {K, N * K, 0};
    s.c = s.r = {G * N, N, 0};
    s.bias = {0, N, 0};
    REQUIRE(gemm_fuses_layer_norm(s, d.info()));
    const GemmLayerNorm ln{gt, bt, K, 0, eps};
    Tensor fused = Tensor::zeros(d, {M, G * N});
    uint64_t launches = d.counters().launches;
    gemm_strided(s, xt, wt, fused, biast, rt, &ln);
    const uint64_t fused_launches = d.counters().launches - launches;

    Tensor xn = Tensor::zeros(d, {M, G * K}), mean = Tensor::zeros(d, {M * G}),
           rstd = Tensor::zeros(d, {M * G});
    layer_norm_grouped(xt.view({M * G, K}), gt, bt, eps, xn.view({M * G, K}), mean, rstd, Tensor());
    Tensor separate = Tensor::zeros(d, {M, G * N});
    launches = d.counters().launches;
    gemm_strided(s, xn, wt, separate, biast, rt);
    // The norm adds no launch: the product alone, plus B's transpose above 16 rows (which a
    // decode's frozen weights make once per decode).
    CHECK(fused_launches == d.counters().launches - launches);
    CHECK(fused_launches == (M <= 16 ? 1u : 2u));
    const std::vector<float> got = fused.to_host();
    CHECK(got == separate.to_host());

    std::vector<double> want(M * G * N);
    for (size_t m = 0; m < M; ++m)
      for (size_t g = 0; g < G; ++g) {
        const float* row = &x[m * G * K + g * K];
        double mu = 0, var = 0;
        for (size_t k = 0; k < K; ++k) mu += row[k];
        mu /= K;
        for (size_t k = 0; k < K; ++k) var += (row[k] - mu) * (row[k] - mu);
        const double rs = 1.0 / std::sqrt(var / K + eps);
        for (size_t n = 0; n < N; ++n) {
          double sum = 0;
          for (size_t k = 0; k < K; ++k)
            sum += ((row[k] - mu) * rs * gain[g * K + k] + beta[g * K + k]) * w[(g * N + n) * K + k];
          want[m * G * N + g * N + n] = sum + bias[g * N + n] + res[m * G * N + g * N + n];
        }
      }
    const CloseReport r = require_close(got, want, 1e-4, 1e-4, "fused");
    INFO(r.message);
    CHECK(r.ok);
  }
}

TEST_CASE("gemm refuses a fused layer norm it cannot run and says why", "[gemm]") {
  Device& d = test::test_device();
  const size_t K = 32, N = 8;
  Tensor w = filled(d, {N, 2000}, 3), gain = filled(d, {2000}, 4), bias = filled(d, {2000}, 5);
  auto run = [&](size_t M, size_t k, bool trans_a, const Tensor& g) {
    GemmSpec s;
    s.m = M, s.n = N, s.k = k, s.trans_b = true, s.trans_a = trans_a;
    s.a = {trans_a ? M : k, 0, 0}, s.b = {k, 0, 0}, s.c = {N, 0, 0};
    Tensor x = filled(d, trans_a ? Shape{k, M} : Shape{M, k}, 6), c = Tensor::zeros(d, {M, N});
    const GemmLayerNorm ln{g, bias, 0, 0, 1e-6f};
    gemm_strided(s, x, w, c, Tensor(), Tensor(), &ln);
  };
  require_shape_error([&] { run(17, 1025, false, gain); }, {"fused layer norm", "M=17", "K=1025"});
  require_shape_error([&] { run(16, K, true, gain); }, {"fused layer norm", "trans_a"});
  require_shape_error([&] { run(40, K, true, gain); }, {"fused layer norm", "trans_a"});
  require_shape_error([&] { run(4, 1025, false, gain); }, {"fused layer norm", "K=1025"});
  require_shape_error([&] { run(4, K, false, filled(d, {K - 1}, 7)); }, {"layer norm gain"});
}
