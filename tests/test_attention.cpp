// Fused attention (core/attention.hpp, core/ag_attention.hpp): op cases against the double
// host reference of the unfused composition, finite-difference gradients, fully masked rows,
// dropout replay, the KV-cache forward, and the autograd op.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>

#include "core/ag_attention.hpp"
#include "core/ag_ops.hpp"
#include "core/basic_ops.hpp"
#include "tests/support/opcase.hpp"
#include "tests/support/opcases/attention_reference.hpp"
#include "tests/opcase_test.hpp"
#include "tests/test_device.hpp"

MOMP_OPCASE_TEST("attention")
MOMP_OPCASE_TEST("attention_backward")

using namespace momp;
using momp::test::test_device;

namespace {

std::vector<double> to_double(const std::vector<float>& v) { return {v.begin(), v.end()}; }

// One attention problem with host inputs, device Vars and the matching host description.
struct Setup {
  AttentionProblem prob;
  AttentionOptions opt;
  std::vector<float> q, k, v, w;  // w: the loss weights, L = sum(out * w)

  Setup(size_t B, size_t Tq, size_t Tk, size_t H, size_t dh, bool causal, std::vector<int32_t> klen = {},
        std::vector<int32_t> qlen = {}, uint64_t seed = 1) {
    Device& d = test_device();
    prob.B = B;
    prob.Tq = Tq;
    prob.Tk = Tk;
    prob.H = H;
    prob.dh = dh;
    prob.causal = causal;
    prob.key_lengths = klen;
    prob.query_lengths = qlen;
    opt.heads = H;
    opt.causal = causal;
    if (!klen.empty()) opt.key_lengths = Tensor::from_host_i32(d, {B}, klen);
    if (!qlen.empty()) opt.query_lengths = Tensor::from_host_i32(d, {B}, qlen);
    prob.scale = attention_scale(opt, dh);
    HostRng rng(seed);
    q = rng.uniform_vector(B * Tq * H * dh, -2, 2);
    k = rng.uniform_vector(B * Tk * H * dh);
    v = rng.uniform_vector(B * Tk * H * dh);
    w = rng.uniform_vector(B * Tq * H * dh);
  }
  Shape qshape() const { return {prob.B, prob.Tq, prob.width()}; }
  Shape kshape() const { return {prob.B, prob.Tk, prob.width()}; }
  double host_loss(const std::vector<double>& Q, const std::vector<double>& K,
                   const std::vector<double>& V) const {
    std::vector<double> out = attention_reference(prob, Q, K, V);
    double l = 0;
    for (size_t i = 0; i < out.size(); ++i) l += out[i] * w[i];
    return l;
  }
};

struct Grads {
  std::vector<float> out, dq, dk, dv;
};

// Forward and backward through the autograd op with L = sum(attention(q, k, v) * w).
Grads run_op(const Setup& s, Tape& tape) {
  Device& d = test_device();
  Var q = Var::with_grad(Tensor::from_host(d, s.qshape(), s.q));
  Var k = Var::with_grad(Tensor::from_host(d, s.kshape(), s.k));
  Var v = Var::with_grad(Tensor::from_host(d, s.kshape(), s.v));
  Var w = Var::constant(Tensor::from_host(d, s.qshape(), s.w));
  Var out = attention(tape, q, k, v, s.opt);
  tape.backward(sum_all(tape, mul(tape, out, w)));
  return {out.value().to_host(), q.grad().to_host(), k.grad().to_host(), v.grad().to_host()};
}

bool all_finite(const std::vector<float>& x) {
  for (float f : x)
    if (!std::isfinite(f)) return false;
  return true;
}

}  // namespace

TEST_CASE("attention op: fused forward and backward equal the unfused double composition", "[attention]") {
  auto [causal, Tq, Tk] = GENERATE(std::make_tuple(true, 33, 33), std::make_tuple(false, 7, 65));
  Setup s(3, Tq, Tk, 2, 32, causal, {(int32_t)Tk, 0, 5}, {(int32_t)Tq, 4, (int32_t)Tq - 1});
  Tape tape(test_device());
  Grads g = run_op(s, tape);
  auto Q = to_double(s.q), K = to_double(s.k), V = to_double(s.v);
  std::vector<double> ref = attention_reference(s.prob, Q, K, V);
  AttentionGrads rg = attention_reference_backward(s.prob, Q, K, V, to_double(s.w));
  // The fused kernels' bound: fused = unfused within 1e-5 (float32 sums of <= 65 terms err ~1e-6).
  CloseReport r =
      merge({require_close(g.out, ref, 1e-5, 1e-5, "out"), require_close(g.dq, rg.dq, 1e-5, 1e-5, "dq"),
             require_close(g.dk, rg.dk, 1e-5, 1e-5, "dk"), require_close(g.dv, rg.dv, 1e-5, 1e-5, "dv")});
  INFO(r.message);
  CHECK(r.ok);
}

TEST_CASE("attention gradients match finite differences with causal and padding masks", "[attention][grad]") {
  // Self-attention (causal + key and query padding) and cross-attention (key + query padding).
  auto [causal, Tq, Tk] = GENERATE(std::make_tuple(true, 7, 7), std::make_tuple(false, 5, 9));
  Setup s(2, Tq, Tk, 2, 8, causal, {(int32_t)Tk, (int32_t)Tk - 3}, {(int32_t)Tq, (int32_t)Tq - 2}, 7);
  Tape tape(test_device());
  Grads g = run_op(s, tape);
  auto Q = to_double(s.q), K = to_double(s.k), V = to_double(s.v);
  // Tolerance: the device's float32 gradients err by ~1e-6 (op cases); the 4-point stencil
  // with eps 1e-3 on a smooth double function errs by ~1e-10.
  const double eps = 1e-3, rtol = 1e-4, atol = 1e-5;
  CloseReport r = merge({check_gradient(
                             g.dq, [&](const std::vector<double>& x) { return s.host_loss(x, K, V); }, Q, eps,
                             80, rtol, atol, "dL/dq"),
                         check_gradient(
                             g.dk, [&](const std::vector<double>& x) { return s.host_loss(Q, x, V); }, K, eps,
                             80, rtol, atol, "dL/dk"),
                         check_gradient(
                             g.dv, [&](const std::vector<double>& x) { return s.host_loss(Q, K, x); }, V, eps,
                             80, rtol, atol, "dL/dv")});
  INFO(r.message);
  CHECK(r.ok);
}

TEST_CASE("attention: fully masked and padded rows give exact zeros, never NaN", "[attention]") {
  const size_t B = 3, T = 9, H = 2, dh = 8, W = H * dh;
  // Batch 0: no key at all (length 0); batch 1: queries 5.. are padding; batch 2: keys 4..
  // hidden.
  Setup s(B, T, T, H, dh, true, {0, (int32_t)T, 4}, {(int32_t)T, 5, (int32_t)T});
  Tape tape(test_device());
  Grads g = run_op(s, tape);
  CHECK(all_finite(g.out));
  CHECK(all_finite(g.dq));
  CHECK(all_finite(g.dk));
  CHECK(all_finite(g.dv));
  auto zero_rows = [&](const std::vector<float>& x, size_t b, size_t t0, size_t t1) {
    for (size_t t = t0; t < t1; ++t)
      for (size_t c = 0; c < W; ++c)
        if (x[(b * T + t) * W + c] != 0.0f) return false;
    return true;
  };
  CHECK(zero_rows(g.out, 0, 0, T));  // no visible key: 0, not NaN
  CHECK(zero_rows(g.dq, 0, 0, T));
  CHECK(zero_rows(g.dk, 0, 0, T));
  CHECK(zero_rows(g.dv, 0, 0, T));
  CHECK(zero_rows(g.out, 1, 5, T));  // padded queries: 0 output and 0 gradient
  CHECK(zero_rows(g.dq, 1, 5, T));
  CHECK(zero_rows(g.dk, 2, 4, T));  // hidden keys: 0 gradient
  CHECK(zero_rows(g.dv, 2, 4, T));
  CHECK(!zero_rows(g.dk, 1, 0, 5));  // keys seen by real queries do get a gradient
}

TEST_CASE("attention dropout replays from its (seed, step, op) key in forward and backward",
          "[attention][dropout]") {
  Device& d = test_device();
  Setup s(2, 33, 33, 2, 32, true, {33, 20}, {33, 30}, 5);
  s.opt.dropout = 0.2f;
  auto run = [&](uint64_t step, bool training) {
    Tape tape(d);
    tape.set_rng(1234, step);
    tape.set_training(training);
    tape.next_rng_op();  // some random op ran before this one: attention gets op 1
    return run_op(s, tape);
  };
  Grads a = run(10, true), b = run(10, true), c = run(11, true), eval = run(10, false);
  CHECK(a.out == b.out);  // same key: same bits
  CHECK(a.dq == b.dq);
  CHECK(a.dk == b.dk);
  CHECK(a.dv == b.dv);
  CHECK(a.out != c.out);  // another step: another mask
  // The backward regenerated the forward's mask: both equal the host composition whose
  // dropout factors come from the host Philox mirror with the same key.
  AttentionProblem p = s.prob;
  p.dropout = 0.2f;
  p.seed = 1234;
  p.step = 10;
  p.op = 1;
  auto Q = to_double(s.q), K = to_double(s.k), V = to_double(s.v);
  AttentionGrads rg = attention_reference_backward(p, Q, K, V, to_double(s.w));
  // The same 1e-5 (dropout scales kept weights by 1.25, sums stay ~1e-6 accurate).
  CloseReport r =
      merge({require_close(a.out, attention_reference(p, Q, K, V), 1e-5, 1e-5, "out"),
             require_close(a.dq, rg.dq, 1e-5, 1e-5, "dq"), require_close(a.dk, rg.dk, 1e-5, 1e-5, "dk"),
             require_close(a.dv, rg.dv, 1e-5, 1e-5, "dv")});
  INFO(r.message);
  CHECK(r.ok);
  // Evaluation mode: no dropout at all.
  CloseReport re = require_close(eval.out, attention_reference(s.prob, Q, K, V), 1e-5, 1e-5, "eval out");
  INFO(re.message);
  CHECK(re.ok);
  // About p of the ~1900 visible weights are dropped (the host mirror; fixed key, so this is
  // deterministic; 0.03 is ~3 standard deviations of the fraction).
  size_t dropped = 0, seen = 0;
  for (size_t bb = 0; bb < p.B; ++bb)
    for (size_t h = 0; h < p.H; ++h)
      for (size_t t = 0; t < p.Tq; ++t)
        for (size_t j = 0; j < p.visible(bb, t); ++j, ++seen) dropped += p.dropout_factor(bb, h, t, j) == 0;
  CHECK(std::fabs((double)dropped / seen - 0.2) < 0.03);
}

TEST_CASE("attention KV-cache forward equals the last rows of the full computation", "[attention]") {
  Device& d = test_device();
  const size_t B = 2, T = 37, H = 2, dh = 32, W = H * dh, Tmax = 48;
  HostRng rng(77);
  std::vector<float> q = rng.uniform_vector(B * T * W, -2, 2), k = rng.uniform_vector(B * T * W),
                     v = rng.uniform_vector(B * T * W);
  AttentionOptions opt;
  opt.heads = H;
  opt.causal = true;
  opt.key_lengths = Tensor::from_host_i32(d, {B}, {(int32_t)T, 30});
  Tensor full = Tensor::empty(d, {B, T, W});
  attention_forward(Tensor::from_host(d, {B, T, W}, q), Tensor::from_host(d, {B, T, W}, k),
                    Tensor::from_host(d, {B, T, W}, v), opt, {}, full, Tensor());
  std::vector<float> all = full.to_host();

  // A cache of Tmax rows filled up to T; the unfilled rows hold NaN, which must never be read.
  std::vector<float> kc(B * Tmax * W, NAN), vc(B * Tmax * W, NAN);
  for (size_t b = 0; b < B; ++b)
    for (size_t i = 0; i < T * W; ++i) {
      kc[b * Tmax * W + i] = k[b * T * W + i];
      vc[b * Tmax * W + i] = v[b * T * W + i];
    }
  Tensor kcache = Tensor::from_host(d, {B, Tmax, W}, kc);
  Tensor vcache = Tensor::from_host(d, {B, Tmax, W}, vc);
  for (size_t r : {size_t(1), size_t(3), size_t(17)}) {
    // Queries for the last r positions, at offset T - r among the cached keys.
    std::vector<float> qlast;
    for (size_t b = 0; b < B; ++b)
      qlast.insert(qlast.end(), q.begin() + (b * T + T - r) * W, q.begin() + (b + 1) * T * W);
    AttentionOptions o = opt;
    o.query_offset = T - r;
    Tensor out = Tensor::empty(d, {B, r, W});
    attention_forward(Tensor::from_host(d, {B, r, W}, qlast), kcache, vcache, o, {}, out, Tensor());
    std::vector<float> got = out.to_host(), want;
    for (size_t b = 0; b < B; ++b)
      want.insert(want.end(), all.begin() + (b * T + T - r) * W, all.begin() + (b + 1) * T * W);
    // Fewer than 16 rows run the one-row-per-work-item kernel, the full computation the 16-row
    // tiles: the same sums in another order, so float rounding (~1e-7) only. 17 rows run the
    // tiles too, whose lanes never depend on each other (a fully masked block leaves a lane's
    // sums bit for bit unchanged): exact.
    const double tol = r < 16 ? 1e-6 : 0.0;
    CloseReport rep = require_close(got, want, tol, tol, "last " + std::to_string(r) + " rows");
    INFO(rep.message);
    CHECK(rep.ok);

    // The same queries as rows T-r.. of a [B, Tmax, W] slab (a decoding step's, written with the
    // keys and values): read at a sentence stride, the same bits; the other rows hold NaN.
    std::vector<float> qslab(B * Tmax * W, NAN);
    for (size_t b = 0; b < B; ++b)
      std::copy(q.begin() + (b * T + T - r) * W, q.begin() + (b + 1) * T * W,
                qslab.begin() + (b * Tmax + T - r) * W);
    const Tensor qs = Tensor::from_host(d, {B * Tmax * W}, qslab);
    o.query_batch_stride = Tmax * W;
    Tensor strided = Tensor::empty(d, {B, r, W});
    attention_forward(Tensor(qs.storage(), qs.offset() + (T - r) * W, {B, r, W}, DType::f32), kcache, vcache,
                      o, {}, strided, Tensor());
    CHECK(strided.to_host() == got);
    // A stride that would read past the buffer is refused.
    const Tensor tail(qs.storage(), qs.offset() + (Tmax - r + 1) * W, {B, r, W}, DType::f32);
    CHECK_THROWS_AS(attention_forward(tail, kcache, vcache, o, {}, strided, Tensor()), ShapeError);
  }
}

TEST_CASE("attention is deterministic and takes one forward and two backward launches", "[attention]") {
  Device& d = test_device();
  Setup s(4, 65, 65, 2, 32, true, {65, 40, 1, 64});
  Tensor q = Tensor::from_host(d, s.qshape(), s.q), k = Tensor::from_host(d, s.kshape(), s.k),
         v = Tensor::from_host(d, s.kshape(), s.v), dout = Tensor::from_host(d, s.qshape(), s.w);
  AttentionDropout drop{0.1f, 9, 2, 4};
  std::vector<std::vector<float>> runs[2];
  for (int rep = 0; rep < 2; ++rep) {
    Tensor out = Tensor::empty(d, s.qshape()), lse = Tensor::empty(d, {4, 2, 65});
    Tensor dq = Tensor::empty(d, s.qshape()), dk = Tensor::empty(d, s.kshape()),
           dv = Tensor::empty(d, s.kshape());
    auto before = d.counters().launches;
    attention_forward(q, k, v, s.opt, drop, out, lse);
    CHECK(d.counters().launches - before == 1);
    before = d.counters().launches;
    attention_backward(q, k, v, out, lse, dout, s.opt, drop, dq, 0, dk, 0, dv, 0);
    CHECK(d.counters().launches - before == 2);
    runs[rep] = {out.to_host(), lse.to_host(), dq.to_host(), dk.to_host(), dv.to_host()};
  }
  for (size_t i = 0; i < runs[0].size(); ++i) {
    INFO("tensor " << i);
    CHECK(std::memcmp(runs[0][i].data(), runs[1][i].data(), runs[0][i].size() * 4) == 0);
  }
}

TEST_CASE("attention op with k and v (or q, k and v) one Var sums their gradients", "[attention]") {
  Device& d = test_device();
  Setup s(2, 9, 9, 2, 8, true, {9, 6});
  Var x = Var::with_grad(Tensor::from_host(d, s.qshape(), s.q));
  Var w = Var::constant(Tensor::from_host(d, s.qshape(), s.w));
  Tape tape(d);
  tape.backward(sum_all(tape, mul(tape, attention(tape, x, x, x, s.opt), w)));
  auto X = to_double(s.q);
  AttentionGrads rg = attention_reference_backward(s.prob, X, X, X, to_double(s.w));
  std::vector<double> sum(X.size());
  for (size_t i = 0; i < sum.size(); ++i) sum[i] = rg.dq[i] + rg.dk[i] + rg.dv[i];
  // The same 1e-5; three float32 gradients are added, each ~1e-6 accurate.
  CloseReport r = require_close(x.grad().to_host(), sum, 1e-5, 1e-5, "dx");
  INFO(r.message);
  CHECK(r.ok);
}

TEST_CASE("attention rejects bad shapes and lengths with ShapeError", "[attention]") {
  Device& d = test_device();
  Tensor q = Tensor::zeros(d, {2, 5, 16}), k = Tensor::zeros(d, {2, 7, 16});
  Tensor out = Tensor::zeros(d, {2, 5, 16});
  AttentionOptions opt;
  opt.heads = 3;  // 16 is not a multiple of 3
  CHECK_THROWS_AS(attention_forward(q, k, k, opt, {}, out, Tensor()), ShapeError);
  opt.heads = 2;
  CHECK_THROWS_AS(attention_forward(q, Tensor::zeros(d, {2, 7, 8}), k, opt, {}, out, Tensor()), ShapeError);
  CHECK_THROWS_AS(attention_forward(q, k, Tensor::zeros(d, {1, 7, 16}), opt, {}, out, Tensor()), ShapeError);
  CHECK_THROWS_AS(attention_forward(q, k, k, opt, {}, Tensor::zeros(d, {2, 7, 16}), Tensor()), ShapeError);
  CHECK_THROWS_AS(attention_forward(q, k, k, opt, {}, out, Tensor::zeros(d, {2, 5})), ShapeError);
  opt.key_lengths = Tensor::zeros(d, {2});  // float, not int32
  CHECK_THROWS_AS(attention_forward(q, k, k, opt, {}, out, Tensor()), ShapeError);
  opt.key_lengths = Tensor::zeros(d, {3}, DType::i32);
  CHECK_THROWS_AS(attention_forward(q, k, k, opt, {}, out, Tensor()), ShapeError);
  opt.key_lengths = Tensor::zeros(d, {2}, DType::i32);
  CHECK_NOTHROW(attention_forward(q, k, k, opt, {}, out, Tensor()));
  // A query sentence stride is forward-only, and smaller than a sentence's rows it would overlap.
  AttentionOptions strided = opt;
  strided.query_batch_stride = 5 * 16 - 1;
  CHECK_THROWS_AS(attention_forward(q, k, k, strided, {}, out, Tensor()), ShapeError);
  strided.query_batch_stride = 5 * 16;
  CHECK_NOTHROW(attention_forward(q, k, k, strided, {}, out, Tensor()));
  Tensor lse = Tensor::zeros(d, {2, 2, 5});
  CHECK_THROWS_AS(attention_backward(q, k, k, out, lse, out, strided, {}, Tensor::zeros(d, {2, 5, 16}), 0.0f,
                                     Tensor(), 0.0f, Tensor(), 0.0f),
                  ShapeError);
}
