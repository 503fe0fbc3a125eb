// Random ops: op cases (device Philox vs the host mirror, bit for bit), dropout replay and
// keying through the tape, training-mode switches, and gradient checks; the noise statistic
// (accumulate_feature_std) over two batches, N = 2 and shape errors.
#include <catch2/catch.hpp>

#include <cmath>

#include "core/ag_noise.hpp"
#include "core/noise.hpp"
#include "core/rng.hpp"
#include "tests/support/opcases/nn_reference.hpp"
#include "tests/nn_grad_util.hpp"
#include "tests/opcase_test.hpp"

using namespace momp;
using namespace momp::test;

MOMP_OPCASE_TEST("noise")

namespace {
std::vector<float> run_dropout(Device& d, const std::vector<float>& x, uint64_t seed, uint64_t step,
                               int skip_ops = 0) {
  Tape tape(d);
  tape.set_rng(seed, step);
  for (int i = 0; i < skip_ops; ++i) tape.next_rng_op();
  Var vx = Var::constant(Tensor::from_host(d, {x.size()}, x));
  return dropout(tape, vx, 0.25f).value().to_host();
}
}  // namespace

TEST_CASE("device Philox equals the host mirror bit for bit", "[noise][rng]") {
  Device& d = test_device();
  for (RngKey key : {RngKey{0, 0, 0}, RngKey{27, 1, 5}, RngKey{~0ull, ~0ull, ~0u}})
    for (bool one_block : {false, true}) {  // momp_random4x8 and momp_random4
      const size_t n = 1027;
      Tensor out = Tensor::empty(d, {n}, DType::i32);
      random_bits(key, out, one_block);
      auto got = out.to_host_i32();
      size_t bad = 0;
      for (size_t i = 0; i < n; ++i)
        bad += (uint32_t)got[i] != random_at(key.seed, key.step, key.op, (uint32_t)i);
      INFO("seed " << key.seed << " step " << key.step << " op " << key.op
                   << (one_block ? " one-block" : " 8-wide"));
      CHECK(bad == 0);
    }
}

TEST_CASE("dropout replays exactly with the same key and differs with another step or op", "[noise]") {
  Device& d = test_device();
  HostRng rng(3);
  std::vector<float> x = rng.uniform_vector(4099, 0.5, 1.5);  // nonzero, so zeros are drops
  auto a = run_dropout(d, x, 42, 7), b = run_dropout(d, x, 42, 7);
  CHECK(a == b);
  CHECK(a != run_dropout(d, x, 42, 8));
  CHECK(a != run_dropout(d, x, 43, 7));
  CHECK(a != run_dropout(d, x, 42, 7, 1));  // the next op index
  size_t dropped = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (a[i] == 0.0f)
      ++dropped;
    else
      CHECK(a[i] == x[i] * (1.0f / 0.75f));  // inverted: kept values scaled by 1 / (1 - p)
  }
  // 4099 Bernoulli(0.25) draws: sd ~28 drops; the fixed key makes this deterministic anyway.
  CHECK(dropped > 900);
  CHECK(dropped < 1150);
}

TEST_CASE("dropout and noise are off outside training and take op indices only in training", "[noise]") {
  Device& d = test_device();
  Tape tape(d);
  tape.set_rng(1, 1);
  Var x = Var::with_grad(Tensor::from_host(d, {5}, {1, 2, 3, 4, 5}));
  Tensor stds = Tensor::from_host(d, {5}, {1, 1, 1, 1, 1});
  tape.set_training(false);
  CHECK(dropout(tape, x, 0.5f).state() == x.state());
  CHECK(add_feature_noise(tape, x, stds, 5.0f).state() == x.state());
  CHECK(tape.next_rng_op() == 0);
  tape.set_training(true);
  dropout(tape, x, 0.0f);  // p = 0 still takes an index
  CHECK(tape.next_rng_op() == 2);
}

TEST_CASE("dropout gradient matches finite differences of the host-mirror mask", "[noise][grad]") {
  Device& d = test_device();
  const size_t n = 203;
  const float p = 0.3f;
  HostRng rng(9);
  std::vector<float> x = rng.uniform_vector(n), w = rng.uniform_vector(n);
  Tape tape(d);
  tape.set_rng(11, 12);
  Var vx = Var::with_grad(Tensor::from_host(d, {n}, x));
  Var y = dropout(tape, vx, p);
  tape.backward(weighted_sum(tape, y, w));
  auto f = [&](const std::vector<double>& xd) {
    std::vector<double> yd(n);
    for (size_t i = 0; i < n; ++i)
      yd[i] = nn_ref::dropout_keep(11, 12, 0, (uint32_t)i, p) ? xd[i] / (1.0 - p) : 0.0;
    return weighted_sum(yd, w);
  };
  // Linear in x: the stencil is exact up to rounding; rtol for the float scale 1 / (1 - p).
  CloseReport r = check_gradient(vx.grad().to_host(), f, as_double(x), 1e-2, n, 1e-6, 1e-7, "dL/dx");
  INFO(r.message);
  CHECK(r.ok);
}

TEST_CASE("feature noise leaves the counter column exact, replays, and passes the gradient through",
          "[noise][grad]") {
  Device& d = test_device();
  const size_t rows = 13, cols = 151;
  HostRng rng(21);
  std::vector<float> x = rng.uniform_vector(rows * cols), w = rng.uniform_vector(rows * cols);
  std::vector<float> s = rng.uniform_vector(cols, 0.01, 0.3);
  Tensor stds = Tensor::from_host(d, {cols}, s);
  std::vector<float> first;
  for (int run = 0; run < 2; ++run) {
    Tape tape(d);
    tape.set_rng(27, 100);
    Var vx = Var::with_grad(Tensor::from_host(d, {rows, cols}, x));
    Var y = add_feature_noise(tape, vx, stds, 5.0f, true);
    auto yv = y.value().to_host();
    for (size_t r = 0; r < rows; ++r) CHECK(yv[r * cols + cols - 1] == x[r * cols + cols - 1]);
    if (run == 0)
      first = yv;
    else
      CHECK(yv == first);
    // The noise has the per-feature scale: |y - x| <= 5 * 5.8 * std for every element.
    for (size_t i = 0; i < yv.size(); ++i)
      CHECK(std::fabs(yv[i] - x[i]) <= 5.0f * 5.8f * s[i % cols] + 1e-6f);
    tape.backward(weighted_sum(tape, y, w));
    CHECK(vx.grad().to_host() == w);  // d(x + noise)/dx = 1
  }
}

TEST_CASE("accumulate_feature_std adds each batch's unbiased per-feature std of pred - target", "[noise]") {
  Device& d = test_device();
  const size_t C = 151;
  HostRng rng(31);
  // Two batches of PT's [B, T, C] with different B x T, summed onto a zeroed acc as over an epoch.
  const Shape s1{2, 5, C}, s2{3, 4, C};
  std::vector<float> p1 = rng.uniform_vector(shape_numel(s1)), t1 = rng.uniform_vector(shape_numel(s1));
  std::vector<float> p2 = rng.uniform_vector(shape_numel(s2), -3, 3),
                     t2 = rng.uniform_vector(shape_numel(s2));
  Tensor P1 = Tensor::from_host(d, s1, p1), T1 = Tensor::from_host(d, s1, t1);
  Tensor P2 = Tensor::from_host(d, s2, p2), T2 = Tensor::from_host(d, s2, t2);
  Tensor acc = Tensor::zeros(d, {C}), again = Tensor::zeros(d, {C});
  const DeviceCounters before = d.counters();
  accumulate_feature_std(P1, T1, acc);
  accumulate_feature_std(P2, T2, acc);
  CHECK(d.counters().launches == before.launches + 2);  // one launch per batch
  CHECK(d.counters().host_syncs == before.host_syncs);  // and no wait
  std::vector<double> ref = nn_ref::feature_std(p1, t1, C), second = nn_ref::feature_std(p2, t2, C);
  for (size_t c = 0; c < C; ++c) ref[c] += second[c];
  const std::vector<float> got = acc.to_host();
  CloseReport r = require_close(got, ref, 2e-6, 1e-7, "acc");
  INFO(r.message);
  CHECK(r.ok);
  // A fixed summation order: the same batches give the same bits.
  accumulate_feature_std(P1, T1, again);
  accumulate_feature_std(P2, T2, again);
  CHECK(again.to_host() == got);

  // N = 2: std = |e_0 - e_1| / sqrt(2); here e rows (1, 2, -3) and (3, 2, 1), onto acc = 1.
  Tensor p = Tensor::from_host(d, {2, 3}, {1, 2, -3, 4, 3, 2}),
         t = Tensor::from_host(d, {2, 3}, {0, 0, 0, 1, 1, 1});
  Tensor one = Tensor::from_host(d, {3}, {1, 1, 1});
  accumulate_feature_std(p, t, one);
  const std::vector<float> two = one.to_host();
  CHECK(two[0] == Approx(1 + 2 / std::sqrt(2.0)).epsilon(1e-6));
  CHECK(two[1] == 1.0f);  // equal errors: std 0
  CHECK(two[2] == Approx(1 + 4 / std::sqrt(2.0)).epsilon(1e-6));

  // Shapes.
  CHECK_THROWS_AS(accumulate_feature_std(P1, T2, acc), ShapeError);
  CHECK_THROWS_WITH(accumulate_feature_std(P1, T2, acc),
                    Catch::Contains("target has shape [3, 4, 151], expected [2, 5, 151]"));
  CHECK_THROWS_WITH(accumulate_feature_std(P1, T1, Tensor::zeros(d, {C - 1})),
                    Catch::Contains("acc has shape [150], expected [151]"));
  Tensor row = Tensor::zeros(d, {1, 1, C});
  CHECK_THROWS_WITH(accumulate_feature_std(row, row, acc),
                    Catch::Contains("1 rows, the unbiased std needs at least 2"));
  Tensor flat = Tensor::zeros(d, {C});
  CHECK_THROWS_AS(accumulate_feature_std(flat, flat, acc), ShapeError);
}
