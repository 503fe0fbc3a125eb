// Losses: op cases (forward + backward vs double references), finite-difference gradient checks
// of the differentiable ops, the two masks on PT-style padding, shape errors, and that a loss
// costs no host round trip.
#include <cmath>
#include <cstring>

#include "core/losses.hpp"
#include "tests/support/opcase.hpp"
#include "tests/opcase_test.hpp"

using namespace momp;
using momp::test::test_device;

MOMP_OPCASE_TEST("cross_entropy")
MOMP_OPCASE_TEST("reg_loss")

namespace {
std::vector<double> to_double(const std::vector<float>& v) { return {v.begin(), v.end()}; }
}  // namespace

TEST_CASE("cross_entropy gradient matches finite differences", "[losses][grad]") {
  Device& d = test_device();
  const size_t B = 3, T = 5, V = 7;
  const int ignore = 2;
  HostRng rng(5);
  std::vector<float> x = rng.uniform_vector(B * T * V, -2.0, 2.0);
  std::vector<int32_t> t(B * T);
  for (auto& v : t) v = (int32_t)(rng.next() % V);  // includes the ignored index 2
  Tensor targets = Tensor::from_host_i32(d, {B, T}, t);
  for (auto [red, smoothing] : {std::pair<CeReduction, float>{CeReduction::mean, 0.0f},
                                {CeReduction::sum, 0.0f},
                                {CeReduction::sum, 0.2f}}) {
    INFO("label smoothing " << smoothing);
    CrossEntropyOptions opt;
    opt.ignore_index = ignore;
    opt.reduction = red;
    opt.scale = 0.5f;
    opt.label_smoothing = smoothing;
    Tape tape(d);
    Var vx = Var::with_grad(Tensor::from_host(d, {B, T, V}, x));
    tape.backward(cross_entropy(tape, vx, targets, opt));
    auto f = [&](const std::vector<double>& z) {
      double s = 0;
      size_t n = 0;
      for (size_t r = 0; r < B * T; ++r) {
        if (t[r] == ignore) continue;
        double mx = -INFINITY, e = 0, mean = 0;
        for (size_t c = 0; c < V; ++c) mx = std::max(mx, z[r * V + c]);
        for (size_t c = 0; c < V; ++c) e += std::exp(z[r * V + c] - mx), mean += z[r * V + c] / V;
        s += mx + std::log(e) - (1 - smoothing) * z[r * V + t[r]] - smoothing * mean;
        ++n;
      }
      return 0.5 * (red == CeReduction::mean ? s / n : s);
    };
    // Smooth everywhere; the kernel is float, the stencil double: 1e-4 relative is float noise.
    CloseReport r =
        check_gradient(vx.grad().to_host(), f, to_double(x), 1e-3, 200, 1e-4, 1e-6, "dCE/dlogits");
    INFO(r.message);
    CHECK(r.ok);
  }
}

TEST_CASE("reg_loss gradients match finite differences", "[losses][grad]") {
  Device& d = test_device();
  const size_t B = 3, T = 6, C = 5, n = B * T * C;
  HostRng rng(9);
  std::vector<float> p = rng.uniform_vector(n), y = rng.uniform_vector(n);
  std::vector<int32_t> len = {6, 2, 4};
  for (size_t b = 0; b < B; ++b)
    for (size_t i = len[b] * C; i < T * C; ++i) y[b * T * C + i] = 0.0f;  // zero padding
  y[7] = 0.0f;  // a zero inside a valid frame: the masks differ here
  Tensor target = Tensor::from_host(d, {B, T, C}, y);
  Tensor lengths = Tensor::from_host_i32(d, {B}, len);
  for (RegKind kind : {RegKind::mse, RegKind::l1})
    for (RegMask mask : {RegMask::nonzero, RegMask::lengths})
      for (RegNorm norm : {RegNorm::pt, RegNorm::valid_mean, RegNorm::frame_mean, RegNorm::sum}) {
        RegLossOptions o{kind, mask, norm, 1.5f};
        Tape tape(d);
        Var vp = Var::with_grad(Tensor::from_host(d, {B, T, C}, p));
        tape.backward(reg_loss(tape, vp, target, o, lengths));
        auto valid = [&](size_t i) {
          if (mask == RegMask::nonzero) return y[i] != 0.0f;
          return (int)((i / C) % T) < len[i / (T * C)];
        };
        auto f = [&](const std::vector<double>& z) {
          double s = 0;
          size_t cnt = 0;
          for (size_t i = 0; i < n; ++i)
            if (valid(i)) {
              double e = z[i] - y[i];
              s += kind == RegKind::l1 ? std::fabs(e) : e * e;
              ++cnt;
            }
          double div = norm == RegNorm::pt           ? double(n) * B
                       : norm == RegNorm::valid_mean ? cnt
                       : norm == RegNorm::frame_mean ? double(cnt) / C
                                                     : 1.0;
          return 1.5 * s / div;
        };
        // L1 has a kink at pred == target: skip points within the stencil of it.
        auto kink = [&](size_t i) { return kind == RegKind::l1 && std::fabs(p[i] - y[i]) < 1e-2; };
        CloseReport r = check_gradient(
            vp.grad().to_host(), f, to_double(p), 1e-3, 200, 1e-4, 1e-8,
            std::string("d") + name_of(kind) + "/" + name_of(mask) + "/" + name_of(norm), kink);
        INFO(r.message);
        CHECK(r.ok);
      }
}

TEST_CASE("the lengths mask and PT's != 0 mask agree on zero-padded targets", "[losses]") {
  Device& d = test_device();
  const size_t B = 4, T = 11, C = 151;
  HostRng rng(21);
  std::vector<float> p = rng.uniform_vector(B * T * C), y = rng.uniform_vector(B * T * C, 0.1, 1.0);
  std::vector<int32_t> len = {11, 3, 7, 1};
  for (size_t b = 0; b < B; ++b)
    for (size_t i = len[b] * C; i < T * C; ++i) y[b * T * C + i] = 0.0f;
  Tensor tp = Tensor::from_host(d, {B, T, C}, p), ty = Tensor::from_host(d, {B, T, C}, y);
  Tensor tl = Tensor::from_host_i32(d, {B}, len);
  for (RegNorm norm : {RegNorm::pt, RegNorm::valid_mean, RegNorm::sum}) {
    Tensor a = Tensor::empty(d, {1}), b = Tensor::empty(d, {1});
    RegLossOptions o;
    o.normalisation = norm;
    reg_loss_forward(tp, ty, tl, o, a);
    o.mask = RegMask::lengths;
    reg_loss_forward(tp, ty, tl, o, b);
    float va = a.to_host()[0], vb = b.to_host()[0];
    CHECK(std::memcmp(&va, &vb, 4) == 0);  // same elements, same order: same bits
  }
}

TEST_CASE("pt normalisation is the valid sum over B*T*C, divided again by B", "[losses]") {
  Device& d = test_device();
  // B=2, T=2, C=1: targets {1, 0 | 2, 0}, preds {3, 5 | 2, 7}: SSE over valid = 4 + 0 = 4.
  Tensor p = Tensor::from_host(d, {2, 2, 1}, {3, 5, 2, 7});
  Tensor y = Tensor::from_host(d, {2, 2, 1}, {1, 0, 2, 0});
  Tensor loss = Tensor::empty(d, {1});
  RegLossOptions o;
  reg_loss_forward(p, y, Tensor(), o, loss);
  CHECK(loss.to_host()[0] == 4.0f / 4.0f / 2.0f);
  o.normalisation = RegNorm::valid_mean;
  reg_loss_forward(p, y, Tensor(), o, loss);
  CHECK(loss.to_host()[0] == 2.0f);
  o.normalisation = RegNorm::sum;
  o.kind = RegKind::l1;
  reg_loss_forward(p, y, Tensor(), o, loss);
  CHECK(loss.to_host()[0] == 2.0f);
}

TEST_CASE("a loss and its backward stay on the device and repeat bit for bit", "[losses][determinism]") {
  Device& d = test_device();
  const size_t N = 77, V = 301;
  HostRng rng(3);
  Tensor logits = Tensor::from_host(d, {N, V}, rng.uniform_vector(N * V, -5, 5));
  std::vector<int32_t> t(N);
  for (auto& v : t) v = (int32_t)(rng.next() % V);
  Tensor targets = Tensor::from_host_i32(d, {N}, t);
  std::vector<float> first_loss, first_grad;
  for (int run = 0; run < 2; ++run) {
    auto syncs = d.counters().host_syncs;
    Tape tape(d);
    Var x = Var::with_grad(logits);
    Var loss = cross_entropy(tape, x, targets);
    tape.backward(loss);
    CHECK(d.counters().host_syncs == syncs);  // nothing read back, nothing waited for
    auto l = loss.value().to_host(), g = x.grad().to_host();
    if (run == 0) {
      first_loss = l;
      first_grad = g;
    } else {
      CHECK(std::memcmp(l.data(), first_loss.data(), 4) == 0);
      CHECK(std::memcmp(g.data(), first_grad.data(), 4 * g.size()) == 0);
    }
  }
}

TEST_CASE("loss arguments are checked", "[losses]") {
  Device& d = test_device();
  Tape tape(d);
  Var x = Var::with_grad(Tensor::zeros(d, {4, 5}));
  CHECK_THROWS_AS(cross_entropy(tape, x, Tensor::zeros(d, {3}, DType::i32)), ShapeError);
  CHECK_THROWS_AS(cross_entropy(tape, x, Tensor::zeros(d, {4})), ShapeError);  // f32 targets
  Var p = Var::with_grad(Tensor::zeros(d, {2, 3, 4}));
  CHECK_THROWS_AS(reg_loss(tape, p, Tensor::zeros(d, {2, 3, 5})), ShapeError);
  RegLossOptions o;
  o.mask = RegMask::lengths;
  CHECK_THROWS_AS(reg_loss(tape, p, Tensor::zeros(d, {2, 3, 4}), o), ShapeError);  // no lengths
  CHECK_THROWS_AS(reg_loss(tape, p, Tensor::zeros(d, {2, 3, 4}), o, Tensor::zeros(d, {3}, DType::i32)),
                  ShapeError);
  CHECK_THROWS_AS(parse_reg_norm("mean"), ConfigError);
  CHECK(parse_reg_norm("valid_mean") == RegNorm::valid_mean);
  CHECK(parse_reg_norm("frame_mean") == RegNorm::frame_mean);
  CHECK(parse_reg_kind("l1") == RegKind::l1);
  CHECK(parse_reg_mask("lengths") == RegMask::lengths);
}
