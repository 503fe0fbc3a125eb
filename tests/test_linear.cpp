// The Linear op (core/ag_linear.hpp): finite-difference checks of dx, dw and db through a
// random projection of y, a weight used twice (its gradient accumulates), no bias, and shapes.
#include <catch2/catch.hpp>
#include <utility>

#include "core/ag_linear.hpp"
#include "core/ag_ops.hpp"
#include "tests/support/opcase.hpp"
#include "tests/test_device.hpp"

using namespace momp;
using momp::test::test_device;

namespace {

std::vector<double> to_double(const std::vector<float>& v) { return {v.begin(), v.end()}; }

// y[r, o] = sum_i x[r, i] w[o, i] + b[o] in double.
std::vector<double> host_linear(const std::vector<double>& x, const std::vector<double>& w,
                                const std::vector<double>* b, size_t rows, size_t in, size_t out) {
  std::vector<double> y(rows * out, 0.0);
  for (size_t r = 0; r < rows; ++r)
    for (size_t o = 0; o < out; ++o) {
      double s = b ? (*b)[o] : 0.0;
      for (size_t i = 0; i < in; ++i) s += x[r * in + i] * w[o * in + i];
      y[r * out + o] = s;
    }
  return y;
}

}  // namespace

TEST_CASE("linear: dx, dw and db match finite differences", "[linear][grad]") {
  Device& d = test_device();
  // Sizes off the GEMM's register blocks (8 rows, 32 columns): 3*7 = 21 rows, in 37, out 33.
  const size_t B = 3, T = 7, In = 37, Out = 33, rows = B * T;
  HostRng rng(17);
  auto x = rng.uniform_vector(rows * In), w = rng.uniform_vector(Out * In), b = rng.uniform_vector(Out);
  auto r = rng.uniform_vector(rows * Out);  // L = sum(y * r): every dy element differs
  for (bool with_bias : {true, false}) {
    Tape tape(d);
    Var vx = Var::with_grad(Tensor::from_host(d, {B, T, In}, x));
    Var vw = Var::with_grad(Tensor::from_host(d, {Out, In}, w));
    Var vb = Var::with_grad(Tensor::from_host(d, {Out}, b));
    Var vr = Var::constant(Tensor::from_host(d, {B, T, Out}, r));
    Var y = linear(tape, vx, vw, with_bias ? &vb : nullptr);
    REQUIRE(y.shape() == Shape{B, T, Out});
    tape.backward(sum_all(tape, mul(tape, y, vr)));

    auto X = to_double(x), W = to_double(w), Bv = to_double(b), R = to_double(r);
    auto loss = [&](const std::vector<double>& xx, const std::vector<double>& ww,
                    const std::vector<double>& bb) {
      auto yy = host_linear(xx, ww, with_bias ? &bb : nullptr, rows, In, Out);
      double s = 0;
      for (size_t i = 0; i < yy.size(); ++i) s += yy[i] * R[i];
      return s;
    };
    // The loss is bilinear, so central differences are exact up to double rounding; the
    // kernels sum In (or rows) float products: 1e-4 relative covers that float noise.
    std::vector<CloseReport> reports = {
        check_gradient(
            vx.grad().to_host(), [&](const std::vector<double>& z) { return loss(z, W, Bv); }, X, 1e-3, 150,
            1e-4, 1e-5, "dL/dx"),
        check_gradient(
            vw.grad().to_host(), [&](const std::vector<double>& z) { return loss(X, z, Bv); }, W, 1e-3, 150,
            1e-4, 1e-5, "dL/dw")};
    if (with_bias)
      reports.push_back(check_gradient(
          vb.grad().to_host(), [&](const std::vector<double>& z) { return loss(X, W, z); }, Bv, 1e-3, 150,
          1e-4, 1e-5, "dL/db"));
    else
      CHECK(!vb.grad().defined());
    CloseReport all = merge(reports);
    INFO(all.message);
    CHECK(all.ok);
  }
}

// The epilogue (LinearEpilogue): y = relu(residual + x w^T + b) in one GEMM, against the host in
// double: values and every gradient, on 7 rows (gemm_nt_rows, a decoding step) and 45 (the
// transposing kernel). |b| >= 0.3 and small x, w, residual keep every pre-activation 0.1 away
// from the ReLU's kink, beyond the differences' step; half the biases are negative.
TEST_CASE("linear: the residual and ReLU epilogue match the host, dresidual included", "[linear][grad]") {
  Device& d = test_device();
  const size_t In = 37, Out = 33;
  HostRng rng(23);
  auto w = rng.uniform_vector(Out * In, -0.05, 0.05), b = rng.uniform_vector(Out, 0.3, 0.6);
  for (size_t i = 0; i < Out; i += 2) b[i] = -b[i];
  for (size_t rows : {7, 45})
    for (bool relu : {false, true}) {
      INFO(rows << " rows, relu " << relu);
      auto x = rng.uniform_vector(rows * In, -0.1, 0.1), res = rng.uniform_vector(rows * Out, -0.1, 0.1);
      auto r = rng.uniform_vector(rows * Out);
      Tape tape(d);
      Var vx = Var::with_grad(Tensor::from_host(d, {rows, In}, x));
      Var vw = Var::with_grad(Tensor::from_host(d, {Out, In}, w));
      Var vb = Var::with_grad(Tensor::from_host(d, {Out}, b));
      Var vres = Var::with_grad(Tensor::from_host(d, {rows, Out}, res));
      Var y = linear(tape, vx, vw, &vb, {&vres, relu});
      tape.backward(sum_all(tape, mul(tape, y, Var::constant(Tensor::from_host(d, {rows, Out}, r)))));

      auto X = to_double(x), W = to_double(w), Bv = to_double(b), Res = to_double(res), R = to_double(r);
      auto forward = [&](const std::vector<double>& xx, const std::vector<double>& ww,
                         const std::vector<double>& bb, const std::vector<double>& rr) {
        auto z = host_linear(xx, ww, &bb, rows, In, Out);
        for (size_t i = 0; i < z.size(); ++i) z[i] = relu ? std::max(z[i] + rr[i], 0.0) : z[i] + rr[i];
        return z;
      };
      auto loss = [&](const std::vector<double>& xx, const std::vector<double>& ww,
                      const std::vector<double>& bb, const std::vector<double>& rr) {
        auto yy = forward(xx, ww, bb, rr);
        double s = 0;
        for (size_t i = 0; i < yy.size(); ++i) s += yy[i] * R[i];
        return s;
      };
      std::vector<CloseReport> reports = {
          require_close(y.value().to_host(), forward(X, W, Bv, Res), 1e-5, 1e-6, "y"),
          check_gradient(
              vx.grad().to_host(), [&](const std::vector<double>& z) { return loss(z, W, Bv, Res); }, X, 1e-3,
              150, 1e-4, 1e-5, "dL/dx"),
          check_gradient(
              vw.grad().to_host(), [&](const std::vector<double>& z) { return loss(X, z, Bv, Res); }, W, 1e-3,
              150, 1e-4, 1e-5, "dL/dw"),
          check_gradient(
              vb.grad().to_host(), [&](const std::vector<double>& z) { return loss(X, W, z, Res); }, Bv, 1e-3,
              150, 1e-4, 1e-5, "dL/db"),
          check_gradient(
              vres.grad().to_host(), [&](const std::vector<double>& z) { return loss(X, W, Bv, z); }, Res,
              1e-3, 150, 1e-4, 1e-5, "dL/dresidual")};
      CloseReport all = merge(reports);
      INFO(all.message);
      CHECK(all.ok);
    }
}

// A decoding step's queries, keys and values (linear_qkv_into_slab): rows pos.. of each
// sentence's three slab parts get x w_p^T + b_p, every other row keeps its value; all three in
// one launch on gemm_nt_rows (at most 16 rows), through the transposed tiled kernel above that.
TEST_CASE("linear_qkv_into_slab writes q k and v into the slab rows from pos in one launch", "[linear]") {
  Device& d = test_device();
  const size_t L = 7, In = 11, Out = 9, pos = 2;
  struct Case {
    size_t B, T;
  };
  for (const Case c : {Case{2, 3}, Case{5, 1}, Case{20, 1}}) {
    const size_t B = c.B, T = c.T;
    INFO("B=" << B << " T=" << T);
    HostRng rng(29 + B);
    const auto x = rng.uniform_vector(B * T * In);
    // Weights, biases and the slab each evenly spaced in one buffer, as a layer holds them.
    const QueryKeyValue w = self_attention_slab(d, {Out, In}), b = self_attention_slab(d, {Out}),
                        slab = self_attention_slab(d, {B, L, Out});
    std::vector<std::vector<float>> wv(3), bv(3), before(3);
    for (size_t p = 0; p < 3; ++p) {
      wv[p] = rng.uniform_vector(Out * In), bv[p] = rng.uniform_vector(Out);
      before[p] = rng.uniform_vector(B * L * Out);
    }
    const Tensor* parts[3][3] = {{&w.q, &b.q, &slab.q}, {&w.k, &b.k, &slab.k}, {&w.v, &b.v, &slab.v}};
    for (size_t p = 0; p < 3; ++p)
      parts[p][0]->copy_from_host(wv[p]), parts[p][1]->copy_from_host(bv[p]),
          parts[p][2]->copy_from_host(before[p]);
    const uint64_t launches = d.counters().launches;
    const StepQueries q =
        linear_qkv_into_slab(Var::constant(Tensor::from_host(d, {B, T, In}, x)), w, b, slab, pos);
    if (B * T <= 16) CHECK(d.counters().launches - launches == 1);
    CHECK(q.q.shape() == Shape{B, T, Out});
    CHECK(q.q.offset() == slab.q.offset() + pos * Out);
    CHECK(q.batch_stride == L * Out);
    for (size_t p = 0; p < 3; ++p) {
      const auto y = host_linear(to_double(x), to_double(wv[p]), nullptr, B * T, In, Out);
      std::vector<double> want(before[p].begin(), before[p].end());
      for (size_t s = 0; s < B; ++s)
        for (size_t t = 0; t < T; ++t)
          for (size_t o = 0; o < Out; ++o)
            want[(s * L + pos + t) * Out + o] = y[(s * T + t) * Out + o] + bv[p][o];
      CloseReport rep = require_close(parts[p][2]->to_host(), want, 1e-5, 1e-6, "slab part");
      INFO("part " << p << ": " << rep.message);
      CHECK(rep.ok);
    }
    const Var xv = Var::constant(Tensor::from_host(d, {B, T, In}, x));
    CHECK_THROWS_AS(linear_qkv_into_slab(xv, w, b, slab, L - T + 1), ShapeError);
    // Weights in two buffers, or out of order, cannot be one launch: refused, not split.
    const Tensor other = Tensor::from_host(d, {Out, In}, wv[1]);
    try {
      linear_qkv_into_slab(xv, {w.q, other, w.v}, b, slab, pos);
      FAIL("weights in two buffers were accepted");
    } catch (const ShapeError& e) {
      CHECK_THAT(e.what(), Catch::Contains("weights: the 3 tensors") && Catch::Contains("evenly spaced"));
    }
    CHECK_THROWS_AS(linear_qkv_into_slab(xv, w, b, {slab.q, slab.v, slab.k}, pos), ShapeError);
  }
}

TEST_CASE("linear: a weight used twice accumulates both gradients", "[linear]") {
  Device& d = test_device();
  const size_t In = 5, Out = 3;
  HostRng rng(2);
  auto w = rng.uniform_vector(Out * In);
  Var vw = Var::with_grad(Tensor::from_host(d, {Out, In}, w));
  Var x1 = Var::constant(Tensor::from_host(d, {2, In}, rng.uniform_vector(2 * In)));
  Var x2 = Var::constant(Tensor::from_host(d, {4, In}, rng.uniform_vector(4 * In)));
  Tape tape(d);
  Var l = add(tape, sum_all(tape, linear(tape, x1, vw)), sum_all(tape, linear(tape, x2, vw)));
  tape.backward(l);
  // dL/dw[o, i] = sum over the rows of both inputs of x[r, i].
  auto a = x1.value().to_host(), c = x2.value().to_host(), g = vw.grad().to_host();
  std::vector<double> ref(Out * In, 0.0);
  for (size_t o = 0; o < Out; ++o)
    for (size_t i = 0; i < In; ++i) {
      for (size_t r = 0; r < 2; ++r) ref[o * In + i] += a[r * In + i];
      for (size_t r = 0; r < 4; ++r) ref[o * In + i] += c[r * In + i];
    }
  // Sums of 6 values in [-1, 1]: a few float roundings.
  CloseReport rep = require_close(g, ref, 1e-6, 1e-6, "dw");
  INFO(rep.message);
  CHECK(rep.ok);
}

TEST_CASE("linear: shapes are checked", "[linear]") {
  Device& d = test_device();
  Tape tape(d);
  Var x = Var::constant(Tensor::zeros(d, {4, 5}));
  Var w = Var::constant(Tensor::zeros(d, {3, 6}));
  CHECK_THROWS_AS(linear(tape, x, w), ShapeError);
  Var w2 = Var::constant(Tensor::zeros(d, {3, 5}));
  Var b = Var::constant(Tensor::zeros(d, {5}));
  CHECK_THROWS_AS(linear(tape, x, w2, &b), ShapeError);
  Var w3 = Var::constant(Tensor::zeros(d, {15}));
  CHECK_THROWS_AS(linear(tape, x, w3), ShapeError);
}

// A pre-norm sublayer's input (core/ag_layer_norm.hpp): left to the products only where
// nothing records and the rows are few; then each product normalises in its own launch and
// gives the bits of layer_norm then linear.
TEST_CASE("pre_norm defers to the products only when nothing records and the rows are few", "[linear]") {
  Device& d = test_device();
  const size_t In = 40, Out = 24;
  HostRng rng(12);
  Var gain = Var::with_grad(Tensor::from_host(d, {In}, rng.uniform_vector(In, 0.5, 1.5)));
  Var beta = Var::with_grad(Tensor::from_host(d, {In}, rng.uniform_vector(In)));
  Var w = Var::with_grad(Tensor::from_host(d, {Out, In}, rng.uniform_vector(Out * In)));
  Var b = Var::with_grad(Tensor::from_host(d, {Out}, rng.uniform_vector(Out)));
  auto x_of = [&](size_t B, size_t T) {
    return Var::constant(Tensor::from_host(d, {B, T, In}, rng.uniform_vector(B * T * In, -2.0, 3.0)));
  };
  Tape recording(d);
  CHECK_FALSE(pre_norm(recording, x_of(2, 3), gain, beta).norm);
  Tape tape(d);
  tape.set_recording(false);
  CHECK_FALSE(pre_norm(tape, x_of(65, 1), gain, beta).norm);  // above a decoding batch of 64
  // gemm_nt_rows at 2 and 16 rows, the tiled kernel at 40 (after B's transpose, which a
  // decode's frozen weights make once per decode).
  for (const auto& [B, T] : {std::pair<size_t, size_t>{2, 1}, {2, 8}, {5, 8}}) {
    INFO("B=" << B << " T=" << T);
    const Var x = x_of(B, T);
    const PreNormed deferred = pre_norm(tape, x, gain, beta);
    REQUIRE(deferred.norm);
    const uint64_t before = d.counters().launches;
    const Var fused = linear(tape, deferred, w, &b);
    CHECK(d.counters().launches - before == (B * T <= 16 ? 1u : 2u));
    const Var separate = linear(tape, layer_norm(tape, x, gain, beta), w, &b);
    CHECK(fused.value().to_host() == separate.value().to_host());
    // Into a decoding slab: rows pos.. of [2, 10, Out], the same bits.
    const QueryKeyValue wp = self_attention_slab(d, {Out, In}), bp = self_attention_slab(d, {Out});
    wp.q.copy_from_host(w.value().to_host()), wp.k.copy_from_host(rng.uniform_vector(Out * In));
    wp.v.copy_from_host(rng.uniform_vector(Out * In));
    bp.q.copy_from_host(b.value().to_host()), bp.k.copy_from_host(rng.uniform_vector(Out));
    bp.v.copy_from_host(rng.uniform_vector(Out));
    const QueryKeyValue c1 = self_attention_slab(d, {B, 10, Out}), c2 = self_attention_slab(d, {B, 10, Out});
    linear_qkv_into_slab(deferred, wp, bp, c1, 1);
    linear_qkv_into_slab(layer_norm(tape, x, gain, beta), wp, bp, c2, 1);
    CHECK(c1.q.to_host() == c2.q.to_host());
    CHECK(c1.k.to_host() == c2.k.to_host());
    CHECK(c1.v.to_host() == c2.v.to_host());
  }
}
