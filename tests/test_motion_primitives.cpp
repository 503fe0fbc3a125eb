// Mixture of motion primitives (docs/moe.md): the batched-expert ops against host
// references and finite differences, expert choice replayed on the host Philox, the balance
// and variance losses (and the literal eq. 9/10 cancellation), the parameter count of docs/model.md (MOMP
// parameter count), grouped experts equal to separate ones, F-/G-step gradient isolation and the KV cache.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>

#include "core/ag_moe.hpp"
#include "core/ag_ops.hpp"
#include "tests/support/opcase.hpp"
#include "core/rng.hpp"
#include "layers/model.hpp"
#include "layers/motion_primitives.hpp"
#include "tests/opcase_test.hpp"
#include "tests/support/opcases/nn_reference.hpp"
#include "tests/test_device.hpp"

using namespace momp;
using momp::test::test_device;

MOMP_OPCASE_TEST("moe")

namespace {

using LossFn = std::function<Var(Tape&, const std::vector<Var>&)>;

// Central differences of the float device loss at every `stride`-th coordinate of each input
// against the tape's backward. Inputs are host values with shapes.
void fd_check(const std::vector<Shape>& shapes, std::vector<std::vector<float>> values, const LossFn& f,
              float eps, double rtol, double atol, size_t stride = 1) {
  Device& d = test_device();
  std::vector<Var> vars;
  for (size_t i = 0; i < shapes.size(); ++i)
    vars.push_back(Var::with_grad(Tensor::from_host(d, shapes[i], values[i])));
  Tape tape(d);
  tape.set_training(false);
  Var loss = f(tape, vars);
  tape.backward(loss);
  auto eval = [&] {
    Tape t(d);
    t.set_training(false);
    t.set_recording(false);
    std::vector<Var> cs;
    for (size_t i = 0; i < shapes.size(); ++i)
      cs.push_back(Var::constant(Tensor::from_host(d, shapes[i], values[i])));
    return (double)f(t, cs).value().to_host()[0];
  };
  for (size_t i = 0; i < shapes.size(); ++i) {
    std::vector<float> g =
        vars[i].grad().defined() ? vars[i].grad().to_host() : std::vector<float>(values[i].size(), 0.0f);
    for (size_t j = 0; j < values[i].size(); j += stride) {
      float orig = values[i][j];
      values[i][j] = orig + eps;
      double up = eval();
      values[i][j] = orig - eps;
      double down = eval();
      values[i][j] = orig;
      double numeric = (up - down) / (2.0 * eps);
      INFO("input " << i << " element " << j << ": analytic " << g[j] << ", numeric " << numeric);
      CHECK(std::fabs(numeric - g[j]) <= rtol * std::fabs(numeric) + atol);
    }
  }
}

Var weighted(Tape& tape, const Var& y, const std::vector<float>& w) {
  return sum_all(tape, mul(tape, y, Var::constant(Tensor::from_host(tape.device(), y.shape(), w))));
}

std::vector<float> softmax_rows(std::vector<float> x, size_t K) {
  for (size_t r = 0; r < x.size() / K; ++r) {
    double m = -1e30, s = 0;
    for (size_t k = 0; k < K; ++k) m = std::max(m, (double)x[r * K + k]);
    for (size_t k = 0; k < K; ++k) s += std::exp(x[r * K + k] - m);
    for (size_t k = 0; k < K; ++k) x[r * K + k] = (float)(std::exp(x[r * K + k] - m) / s);
  }
  return x;
}

std::string mixture_yaml(size_t K, size_t d_r, size_t h, size_t layers, size_t heads, size_t ff,
                         bool pe = false, const std::string& extra = "") {
  std::string net = "    hidden_size: " + std::to_string(h) + "\n    num_layers: " + std::to_string(layers) +
                    "\n    num_heads: " + std::to_string(heads) + "\n    ff_size: " + std::to_string(ff) +
                    "\n    positional_encoding: " + (pe ? "true" : "false") + "\n";
  // r's width is the parent's knowledge (PoseHead::Args), kept beside the section here.
  return "input_size: " + std::to_string(d_r) +
         "\nmixture:\n  type: motion_primitives\n  num_experts: " + std::to_string(K) + "\n" + extra +
         "  expert:\n" + net + "  gating:\n" + net;
}

/// The mixture's outputs, by name.
struct MixtureOutput {
  Var y, alpha, experts;
  Tensor choice;
};

MixtureOutput mixture_output(const Outputs& o) {
  MixtureOutput m{o.get("frames"), o.get("alpha"), o.get("experts"), Tensor()};
  if (o.has("choice")) m.choice = o.get("choice").value();
  return m;
}

struct Mixture {
  ParamGroups groups;
  ParamGroup& experts = groups.get("main");
  ParamGroup& gating = groups.get("gating");
  std::unique_ptr<MotionPrimitives> layer;
  Mixture(const std::string& yaml, size_t frame = 151, uint64_t seed = 5) {
    auto root = ConfigNode::load_string(yaml, "moe.yaml");
    LayerBuild build{&groups, &experts, 0, 0, frame};
    layer = std::make_unique<MotionPrimitives>(MotionPrimitives::Options::from_yaml(root.section("mixture")),
                                               PoseHead::Args{root.require_size("input_size")}, build, "moe");
    experts.finalize(test_device(), seed);
    gating.finalize(test_device(), seed + 1);
  }
  Outputs out;  ///< the last run()'s outputs, by name
  MixtureOutput run(Tape& tape, const Var& r, const Tensor& lengths, const MixtureRun& run) {
    out = Outputs();
    layer->forward(tape, r, lengths, run, out);
    return mixture_output(out);
  }
  MixtureOutput step(Tape& tape, const Var& r, StepState* state, const MixtureRun& run) {
    Outputs o;
    layer->step(tape, r, state, run, o);
    return mixture_output(o);
  }
  /// L_B + L_V (weights 1), the head's "balance" and "variance" terms.
  Var gate_weighted(Tape& tape, const Var& alpha, const Tensor& lengths) {
    Var both = alpha_losses(tape, alpha, lengths, layer->options().literal_eq9_eq10);
    return add(tape, slice(tape, both, 0, 0, 1), slice(tape, both, 0, 1, 2));
  }
};

}  // namespace

TEST_CASE("grouped_linear matches per-group host Linears and finite differences", "[moe]") {
  Device& d = test_device();
  const size_t G = 3, rows = 7, in = 5, out = 4;
  HostRng rng(3);
  auto w = rng.uniform_vector(G * out * in), b = rng.uniform_vector(G * out);
  for (bool shared : {true, false}) {
    INFO("shared input " << shared);
    const size_t xc = shared ? in : G * in;
    auto x = rng.uniform_vector(rows * xc);
    Tape tape(d);
    Var wv = Var::constant(Tensor::from_host(d, {G, out, in}, w)),
        bv = Var::constant(Tensor::from_host(d, {G, out}, b));
    auto y = grouped_linear(tape, Var::constant(Tensor::from_host(d, {rows, xc}, x)), wv, &bv, shared)
                 .value()
                 .to_host();
    const std::vector<double> ref = nn_ref::grouped_linear(x, w, b, rows, G, in, out, shared);
    CloseReport rep = require_close(y, ref, 1e-5, 1e-5);  // float sums of 5 products
    INFO(rep.message);
    CHECK(rep.ok);
    auto wl = rng.uniform_vector(rows * G * out);
    fd_check(
        {{rows, xc}, {G, out, in}, {G, out}}, {x, w, b},
        [&](Tape& t, const std::vector<Var>& v) {
          return weighted(t, grouped_linear(t, v[0], v[1], &v[2], shared), wl);
        },
        1e-2f, 1e-2, 2e-3);  // bilinear: central differences exact up to float rounding
  }
}

// The epilogue (core/ag_moe.hpp, LinearEpilogue): y = relu(residual + x_g w_g^T + b_g) in one
// GEMM. Inputs keep every pre-activation at least 0.1 from the ReLU's kink (|b| >= 0.3, the rest
// small), so central differences of step 1e-2 never cross it; half the biases are negative, so
// both sides of the ReLU are checked.
TEST_CASE("grouped_linear's residual and ReLU epilogue match the host and finite differences", "[moe]") {
  Device& d = test_device();
  const size_t G = 3, in = 5, out = 4;
  HostRng rng(5);
  auto w = rng.uniform_vector(G * out * in, -0.1, 0.1), b = rng.uniform_vector(G * out, 0.3, 0.6);
  for (size_t i = 0; i < b.size(); i += 2) b[i] = -b[i];
  // 7 rows: gemm_nt_rows (a decoding step); 45: the transposing kernel's edge path.
  for (size_t rows : {7, 45})
    for (bool shared : {true, false})
      for (bool relu : {false, true}) {
        INFO(rows << " rows, shared input " << shared << ", relu " << relu);
        const size_t xc = shared ? in : G * in;
        auto x = rng.uniform_vector(rows * xc, -0.2, 0.2),
             res = rng.uniform_vector(rows * G * out, -0.1, 0.1);
        Tape tape(d);
        Var wv = Var::constant(Tensor::from_host(d, {G, out, in}, w)),
            bv = Var::constant(Tensor::from_host(d, {G, out}, b)),
            rv = Var::constant(Tensor::from_host(d, {rows, G * out}, res));
        auto y = grouped_linear(tape, Var::constant(Tensor::from_host(d, {rows, xc}, x)), wv, &bv, shared,
                                {&rv, relu})
                     .value()
                     .to_host();
        std::vector<double> ref = nn_ref::grouped_linear(x, w, b, rows, G, in, out, shared);
        for (size_t j = 0; j < ref.size(); ++j)
          ref[j] = relu ? std::max(ref[j] + res[j], 0.0) : ref[j] + res[j];
        CloseReport rep = require_close(y, ref, 1e-5, 1e-6);
        INFO(rep.message);
        CHECK(rep.ok);
        auto wl = rng.uniform_vector(rows * G * out);
        fd_check(
            {{rows, xc}, {G, out, in}, {G, out}, {rows, G * out}}, {x, w, b, res},
            [&](Tape& t, const std::vector<Var>& v) {
              return weighted(t, grouped_linear(t, v[0], v[1], &v[2], shared, {&v[3], relu}), wl);
            },
            1e-2f, 1e-2, 2e-3);
      }
}

// The experts' and the gating network's queries, keys and values: at T = 1 (a decoding step)
// one launch for groups and the three projections, at T > 1 one per projection.
TEST_CASE("grouped_linear_qkv_into_slab writes each group's q k and v into the slab rows from pos", "[moe]") {
  Device& d = test_device();
  const size_t G = 3, L = 5, in = 4, out = 6, pos = 3;
  struct Case {
    size_t B, T;
    uint64_t launches;  // 0: not counted (the tiled kernel's transposes)
  };
  for (const Case c : {Case{2, 2, 3}, Case{4, 1, 1}, Case{20, 1, 0}}) {
    const size_t B = c.B, T = c.T;
    INFO("B=" << B << " T=" << T);
    HostRng rng(31 + B);
    const auto x = rng.uniform_vector(B * T * G * in);
    const QueryKeyValue w = self_attention_slab(d, {G, out, in}), b = self_attention_slab(d, {G, out}),
                        slab = self_attention_slab(d, {B, L, G * out});
    std::vector<std::vector<float>> wv(3), bv(3), before(3);
    for (size_t p = 0; p < 3; ++p) {
      wv[p] = rng.uniform_vector(G * out * in), bv[p] = rng.uniform_vector(G * out);
      before[p] = rng.uniform_vector(B * L * G * out);
    }
    const Tensor* parts[3][3] = {{&w.q, &b.q, &slab.q}, {&w.k, &b.k, &slab.k}, {&w.v, &b.v, &slab.v}};
    for (size_t p = 0; p < 3; ++p)
      parts[p][0]->copy_from_host(wv[p]), parts[p][1]->copy_from_host(bv[p]),
          parts[p][2]->copy_from_host(before[p]);
    const uint64_t launches = d.counters().launches;
    const StepQueries q =
        grouped_linear_qkv_into_slab(Var::constant(Tensor::from_host(d, {B, T, G * in}, x)), w, b, slab, pos);
    if (c.launches) CHECK(d.counters().launches - launches == c.launches);
    CHECK(q.q.offset() == slab.q.offset() + pos * G * out);
    CHECK(q.batch_stride == L * G * out);
    for (size_t p = 0; p < 3; ++p) {
      std::vector<double> want(before[p].begin(), before[p].end());
      for (size_t s = 0; s < B; ++s)
        for (size_t t = 0; t < T; ++t)
          for (size_t g = 0; g < G; ++g)
            for (size_t o = 0; o < out; ++o) {
              double z = bv[p][g * out + o];
              for (size_t i = 0; i < in; ++i)
                z += (double)wv[p][(g * out + o) * in + i] * x[(s * T + t) * G * in + g * in + i];
              want[((s * L + pos + t) * G + g) * out + o] = z;
            }
      CloseReport rep = require_close(parts[p][2]->to_host(), want, 1e-5, 1e-6, "slab part");
      INFO("part " << p << ": " << rep.message);
      CHECK(rep.ok);
    }
  }
}

TEST_CASE("grouped_layer_norm normalises each group with its own gain and bias", "[moe]") {
  Device& d = test_device();
  const size_t G = 3, rows = 5, C = 6;
  HostRng rng(4);
  auto x = rng.uniform_vector(rows * G * C, -2, 2), g = rng.uniform_vector(G * C, 0.5, 1.5),
       b = rng.uniform_vector(G * C);
  Tape tape(d);
  auto y = grouped_layer_norm(tape, Var::constant(Tensor::from_host(d, {rows, G * C}, x)),
                              Var::constant(Tensor::from_host(d, {G, C}, g)),
                              Var::constant(Tensor::from_host(d, {G, C}, b)))
               .value()
               .to_host();
  std::vector<double> ref(x.size());
  for (size_t r = 0; r < rows * G; ++r) {
    double m = 0, v = 0;
    for (size_t c = 0; c < C; ++c) m += x[r * C + c] / (double)C;
    for (size_t c = 0; c < C; ++c) v += (x[r * C + c] - m) * (x[r * C + c] - m) / (double)C;
    for (size_t c = 0; c < C; ++c) {
      size_t j = (r % G) * C + c;
      ref[r * C + c] = (x[r * C + c] - m) / std::sqrt(v + kLayerNormEps) * g[j] + b[j];
    }
  }
  CloseReport rep = require_close(y, ref, 1e-4, 1e-5);
  INFO(rep.message);
  CHECK(rep.ok);
  auto wl = rng.uniform_vector(x.size());
  fd_check(
      {{rows, G * C}, {G, C}, {G, C}}, {x, g, b},
      [&](Tape& t, const std::vector<Var>& v) {
        return weighted(t, grouped_layer_norm(t, v[0], v[1], v[2]), wl);
      },
      1e-2f, 3e-2, 3e-3);  // eps 1e-2 on O(1) inputs: second-order error of the normalisation
}

TEST_CASE("moe_blend and moe_select: forward and backward against finite differences", "[moe]") {
  Device& d = test_device();
  const size_t B = 2, T = 3, K = 4, F = 5;
  HostRng rng(5);
  auto ye = rng.uniform_vector(B * T * K * F), alpha = softmax_rows(rng.uniform_vector(B * T * K, -2, 2), K);
  auto wl = rng.uniform_vector(B * T * F);
  std::vector<int32_t> choice = {0, 3, 1, 2, 2, 0};
  Tensor ch = Tensor::from_host_i32(d, {B, T}, choice);
  Tape tape(d);
  Var yv = Var::constant(Tensor::from_host(d, {B, T, K * F}, ye));
  auto blend =
      moe_blend(tape, yv, Var::constant(Tensor::from_host(d, {B, T, K}, alpha)), F).value().to_host();
  auto sel = moe_select(tape, yv, ch, F).value().to_host();
  for (size_t r = 0; r < B * T; ++r)
    for (size_t f = 0; f < F; ++f) {
      double s = 0;
      for (size_t k = 0; k < K; ++k) s += (double)alpha[r * K + k] * ye[(r * K + k) * F + f];
      CHECK(blend[r * F + f] == Approx(s).margin(1e-6));
      CHECK(sel[r * F + f] == ye[(r * K + (size_t)choice[r]) * F + f]);
    }
  fd_check(
      {{B, T, K * F}, {B, T, K}}, {ye, alpha},
      [&](Tape& t, const std::vector<Var>& v) { return weighted(t, moe_blend(t, v[0], v[1], F), wl); }, 1e-2f,
      1e-2, 1e-3);
  fd_check(
      {{B, T, K * F}}, {ye},
      [&](Tape& t, const std::vector<Var>& v) { return weighted(t, moe_select(t, v[0], ch, F), wl); }, 1e-2f,
      1e-2, 1e-3);
}

TEST_CASE("choose_expert replays the host Philox draw, skips masked experts, argmax takes the first largest",
          "[moe]") {
  Device& d = test_device();
  const size_t rows = 333, K = 5;
  HostRng rng(6);
  // Masked experts keep a non-zero alpha here: the draw must ignore it, not rely on the softmax.
  auto alpha = softmax_rows(rng.uniform_vector(rows * K, -2, 2), K);
  Tensor a = Tensor::from_host(d, {rows, K}, alpha);
  const std::vector<int32_t> mask13 = {0, 1, 0, 1, 0};
  RngKey key{11, 7, 3};
  for (bool with_mask : {false, true}) {
    const std::vector<int32_t> masked = with_mask ? mask13 : std::vector<int32_t>(K, 0);
    Tensor mask = with_mask ? Tensor::from_host_i32(d, {K}, mask13) : Tensor();
    const size_t active = with_mask ? 3 : K;
    for (float eps : {0.0f, 0.25f, 1.0f}) {
      INFO("mask " << with_mask << " eps " << eps);
      auto c = choose_expert(a, mask, eps, false, key).to_host_i32();
      // The kernel's float arithmetic in its order: the same pick to the bit.
      const float share = eps / (float)active;
      for (size_t r = 0; r < rows; ++r) {
        float total = 0, acc = 0;
        for (size_t k = 0; k < K; ++k)
          if (!masked[k]) total += (1.0f - eps) * alpha[r * K + k] + share;
        float target = uniform_from_bits(random_at(key.seed, key.step, key.op, (uint32_t)r)) * total;
        int pick = -1, last = -1;
        for (size_t k = 0; k < K && pick < 0; ++k) {
          if (masked[k]) continue;
          last = (int)k;
          acc += (1.0f - eps) * alpha[r * K + k] + share;
          if (acc >= target) pick = (int)k;
        }
        if (pick < 0) pick = last;
        REQUIRE(c[r] == pick);
        REQUIRE(masked[(size_t)c[r]] == 0);
      }
    }
    auto am = choose_expert(a, mask, 0.0f, true, key).to_host_i32();
    for (size_t r = 0; r < rows; ++r) {
      REQUIRE(masked[(size_t)am[r]] == 0);
      for (size_t k = 0; k < K; ++k)
        if (!masked[k]) CHECK(alpha[r * K + k] <= alpha[r * K + (size_t)am[r]]);
    }
  }
  // The frequencies follow (1 - eps) alpha + eps / K over many draws of one distribution.
  const size_t n = 20000;
  std::vector<float> one(n * K);
  for (size_t r = 0; r < n; ++r)
    for (size_t k = 0; k < K; ++k) one[r * K + k] = alpha[k];
  auto c = choose_expert(Tensor::from_host(d, {n, K}, one), Tensor(), 0.5f, false, key).to_host_i32();
  std::vector<double> freq(K, 0);
  for (int v : c) freq[(size_t)v] += 1.0 / n;
  for (size_t k = 0; k < K; ++k) CHECK(freq[k] == Approx(0.5 * alpha[k] + 0.1).margin(0.015));  // ~4 sigma
}

TEST_CASE("sample at eps = 1 with a mask: never a masked expert, the unmasked ones equally often", "[moe]") {
  Device& d = test_device();
  const size_t n = 20000, K = 5;
  // alpha puts 0.9 on masked expert 0: at eps = 1 alpha must not matter at all.
  std::vector<float> alpha(n * K, 0.025f);
  for (size_t r = 0; r < n; ++r) alpha[r * K] = 0.9f;
  const std::vector<int32_t> masked = {1, 0, 1, 0, 0};
  auto c = choose_expert(Tensor::from_host(d, {n, K}, alpha), Tensor::from_host_i32(d, {K}, masked), 1.0f,
                         false, RngKey{5, 1, 0})
               .to_host_i32();
  std::vector<double> freq(K, 0);
  for (int v : c) freq[(size_t)v] += 1.0 / n;
  CHECK(freq[0] == 0.0);
  CHECK(freq[2] == 0.0);
  // One third each; sigma = sqrt(2/9 / n) = 0.0033, so 0.015 is about 4.5 sigma.
  for (size_t k : {1, 3, 4}) CHECK(freq[k] == Approx(1.0 / 3.0).margin(0.015));
}

TEST_CASE("mix_uniform: (1 - eps) alpha + eps / K_active on unmasked experts, exactly 0 on masked", "[moe]") {
  Device& d = test_device();
  const size_t B = 2, T = 3, K = 4, F = 5;
  HostRng rng(15);
  auto ye = rng.uniform_vector(B * T * K * F), alpha = softmax_rows(rng.uniform_vector(B * T * K, -2, 2), K);
  auto wl = rng.uniform_vector(B * T * F);
  const std::vector<int32_t> mask1 = {0, 1, 0, 0};
  for (bool with_mask : {false, true})
    for (float eps : {0.3f, 1.0f}) {
      INFO("mask " << with_mask << " eps " << eps);
      Tensor mask = with_mask ? Tensor::from_host_i32(d, {K}, mask1) : Tensor();
      const double active = with_mask ? 3.0 : (double)K;
      Tape tape(d);
      Var yv = Var::constant(Tensor::from_host(d, {B, T, K * F}, ye));
      Var w = mix_uniform(tape, Var::constant(Tensor::from_host(d, {B, T, K}, alpha)), eps, mask);
      auto wh = w.value().to_host();
      auto y = moe_blend(tape, yv, w, F).value().to_host();
      for (size_t r = 0; r < B * T; ++r) {
        std::vector<double> ref(K);
        for (size_t k = 0; k < K; ++k) {
          const bool off = with_mask && mask1[k];
          ref[k] = off ? 0.0 : (1.0 - eps) * alpha[r * K + k] + eps / active;
          if (off)
            CHECK(wh[r * K + k] == 0.0f);  // exactly, though alpha is not 0 there
          else
            CHECK(wh[r * K + k] == Approx(ref[k]).margin(1e-7));
        }
        for (size_t f = 0; f < F; ++f) {
          double s = 0;
          for (size_t k = 0; k < K; ++k) s += ref[k] * ye[(r * K + k) * F + f];
          CHECK(y[r * F + f] == Approx(s).margin(1e-6));
        }
      }
      fd_check(
          {{B, T, K * F}, {B, T, K}}, {ye, alpha},
          [&](Tape& t, const std::vector<Var>& v) {
            return weighted(t, moe_blend(t, v[0], mix_uniform(t, v[1], eps, mask), F), wl);
          },
          1e-2f, 1e-2, 1e-3);  // bilinear in (ye, alpha): central differences exact up to rounding
    }
}

TEST_CASE("balance and variance losses: values, literal eq. 9 + 10 = 0, gradients", "[moe]") {
  Device& d = test_device();
  const size_t B = 3, T = 4, K = 6;
  HostRng rng(7);
  auto alpha = softmax_rows(rng.uniform_vector(B * T * K, -3, 3), K);
  std::vector<int32_t> len = {4, 2, 3};
  Tensor lengths = Tensor::from_host_i32(d, {B}, len);
  double n = 0, lb_lit = 0, lv_lit = 0;
  std::vector<double> mean(K, 0);
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < (size_t)len[b]; ++t) {
      const float* a = &alpha[(b * T + t) * K];
      double m = 0, var = 0, dev = 0;
      for (size_t k = 0; k < K; ++k) m += a[k] / (double)K;
      for (size_t k = 0; k < K; ++k) {
        var += (a[k] - m) * (a[k] - m) / K;
        dev += (a[k] - 1.0 / K) * (a[k] - 1.0 / K) / K;
        mean[k] += a[k];
      }
      lb_lit += dev, lv_lit -= var, n += 1;
    }
  double lb = 0;
  for (size_t k = 0; k < K; ++k) lb += (mean[k] / n - 1.0 / K) * (mean[k] / n - 1.0 / K) / K;
  Tape tape(d);
  Var av = Var::constant(Tensor::from_host(d, {B, T, K}, alpha));
  auto rec = alpha_losses(tape, av, lengths, false).value().to_host();
  auto lit = alpha_losses(tape, av, lengths, true).value().to_host();
  CHECK(rec[0] == Approx(lb).epsilon(1e-4));
  CHECK(rec[1] == Approx(lv_lit / n).epsilon(1e-4));
  CHECK(lit[0] == Approx(lb_lit).epsilon(1e-4));
  CHECK(lit[1] == Approx(lv_lit).epsilon(1e-4));
  // docs/model.md, Balance and variance losses: as printed, eq. 9 is sum_u var_k(alpha_u) exactly, so L_B +
  // L_V = 0 to float rounding (a few ulps of the sum), for any alpha on the simplex.
  CHECK(std::fabs(lit[0] + lit[1]) <= 1e-6 * std::fabs(lit[0]) + 1e-7);
  CHECK(lit[0] > 0.01f);  // not trivially zero
  // Gradients (unconstrained alpha): w0 L_B + w1 L_V through slices.
  for (bool literal : {false, true})
    fd_check(
        {{B, T, K}}, {alpha},
        [&](Tape& t, const std::vector<Var>& v) {
          Var l = alpha_losses(t, v[0], lengths, literal);
          return add(t, scale(t, slice(t, l, 0, 0, 1), 0.7f), scale(t, slice(t, l, 0, 1, 2), 1.3f));
        },
        1e-2f, 1e-2, 1e-4);  // quadratic: central differences are exact up to rounding
}

TEST_CASE("the mixture has 3.593M expert and 0.431M gating parameters (docs/model.md)", "[moe]") {
  // Per network: input Linear d_r -> h, L layers of (2 LN + 4 attention Linears h -> h + FF
  // h -> f -> h), a final LN and an output Linear h -> out.
  auto net = [](size_t d_r, size_t h, size_t L, size_t f, size_t out) {
    size_t ln = 2 * h, attn = 4 * (h * h + h), ff = h * f + f + f * h + h;
    return (d_r * h + h) + L * (2 * ln + attn + ff) + ln + (h * out + out);
  };
  const size_t experts = 8 * net(256, 128, 2, 512, 151), gating = net(256, 128, 2, 512, 8);
  CHECK(experts == 3593400);
  CHECK(gating == 430728);
  Mixture m(mixture_yaml(8, 256, 128, 2, 2, 512));
  CHECK(m.experts.count() == experts);
  CHECK(m.gating.count() == gating);
  CHECK(m.layer->param_count() == experts + gating);
  CHECK(describe_tree(*m.layer).find(std::to_string(experts + gating)) != std::string::npos);
  // Stacked weights are Xavier per expert: bound sqrt(6 / (in + out)) of one [out, in] matrix.
  auto values = m.experts.values().to_host();
  for (const auto& p : m.experts.params())
    if (p->name == "moe.experts.input_layer.weight") {
      const double bound = std::sqrt(6.0 / (256 + 128));
      double mx = 0;
      for (size_t i = 0; i < shape_numel(p->shape); ++i)
        mx = std::max(mx, (double)std::fabs(values[p->offset + i]));
      CHECK(mx <= bound);
      CHECK(mx > 0.99 * bound);
    }
}

TEST_CASE("the K batched experts equal K separate one-expert networks", "[moe]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 5, dr = 6, F = 7;
  Mixture big(mixture_yaml(K, dr, 8, 2, 2, 12), F, 21);
  HostRng rng(8);
  Tensor r = Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {5, 3});
  Tape tape(d);
  tape.set_training(false);
  auto all = big.layer->experts().forward(tape, Var::constant(r), lengths).value().to_host();
  auto big_vals = big.experts.values().to_host();
  for (size_t k = 0; k < K; ++k) {
    Mixture one(mixture_yaml(1, dr, 8, 2, 2, 12), F, 99);
    auto vals = one.experts.values().to_host();
    for (size_t p = 0; p < one.experts.params().size(); ++p) {
      const Param& dst = *one.experts.params()[p];
      const Param& src = *big.experts.params()[p];
      REQUIRE(src.name == dst.name);
      size_t n = shape_numel(dst.shape);
      for (size_t i = 0; i < n; ++i) vals[dst.offset + i] = big_vals[src.offset + k * n + i];
    }
    one.experts.values().copy_from_host(vals);
    auto y = one.layer->experts().forward(tape, Var::constant(r), lengths).value().to_host();
    std::vector<float> slice_k;
    for (size_t row = 0; row < B * T; ++row)
      for (size_t f = 0; f < F; ++f) slice_k.push_back(all[(row * K + k) * F + f]);
    CloseReport rep = require_close(y, slice_k, 1e-5, 1e-5);  // same math, GEMM order may differ
    INFO("expert " << k << ": " << rep.message);
    CHECK(rep.ok);
  }
}

TEST_CASE("a tiny mixture's gradients match finite differences (blend, with and without epsilon)",
          "[moe][grad]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 4, dr = 5, F = 3;
  Mixture m(mixture_yaml(K, dr, 4, 1, 2, 6), F, 31);
  HostRng rng(9);
  Tensor r = Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {4, 3});
  Tensor w = Tensor::from_host(d, {B, T, F}, rng.uniform_vector(B * T * F));
  for (const MixtureRun& run : {MixtureRun{}, MixtureRun{MixtureMode::blend, 0.4f, {1}}}) {
    INFO("eps " << run.epsilon << ", " << run.masked_experts.size() << " masked");
    auto loss_of = [&](Tape& tape) {
      MixtureOutput o = m.run(tape, Var::constant(r), lengths, run);
      return add(tape, sum_all(tape, mul(tape, o.y, Var::constant(w))),
                 scale(tape, m.gate_weighted(tape, o.alpha, lengths), 0.1f));
    };
    for (ParamGroup* g : {&m.experts, &m.gating}) {
      Tape tape(d);
      tape.set_training(false);
      m.experts.zero_grad();
      m.gating.zero_grad();
      tape.backward(loss_of(tape));
      auto grads = g->grads().to_host();
      auto values = g->values().to_host();
      Tape eval(d);
      eval.set_training(false);
      eval.set_recording(false);
      size_t checked = 0;
      for (size_t i = 0; i < g->size(); i += 7) {
        if (grads[i] == 0.0f) continue;
        float orig = values[i];
        auto at = [&](float v) {
          values[i] = v;
          g->values().copy_from_host(values);
          return (double)loss_of(eval).value().to_host()[0];
        };
        // eps 5e-4: with ff 6 and d 4, 2e-3 moved a ReLU across its kink on one coordinate (3%
        // off); the O(1) float loss still resolves the difference to about 2e-4.
        const float eps = 5e-4f;
        double numeric = (at(orig + eps) - at(orig - eps)) / (2.0 * eps);
        at(orig);
        INFO(g->name() << " element " << i << ": analytic " << grads[i] << ", numeric " << numeric);
        CHECK(std::fabs(numeric - grads[i]) <= 2e-2 * std::fabs(numeric) + 2e-3);
        ++checked;
      }
      CHECK(checked > 10);
    }
  }
}

TEST_CASE("F step: frozen gating records nothing, experts get gradients only where sampled", "[moe]") {
  Device& d = test_device();
  const size_t K = 4, B = 2, T = 6, dr = 6, F = 5;
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8), F, 41);
  HostRng rng(10);
  Var r =
      Var::with_grad(Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr)));  // translation output
  Tensor lengths = Tensor::from_host_i32(d, {B}, {6, 4});
  m.gating.set_requires_grad(false);
  m.experts.zero_grad();
  m.gating.zero_grad();
  Tape tape(d);
  tape.set_rng(1, 2);
  MixtureOutput o = m.run(tape, r, lengths, MixtureRun{MixtureMode::sample, 0.3f, {}});
  CHECK_FALSE(o.alpha.requires_grad());
  REQUIRE(o.choice.defined());
  tape.backward(sum_all(
      tape, mul(tape, o.y,
                Var::constant(Tensor::from_host(d, {B, T, F}, rng.uniform_vector(B * T * F, 0.5, 1.0))))));
  for (float g : m.gating.grads().to_host()) REQUIRE(g == 0.0f);
  auto choice = o.choice.to_host_i32();
  auto dye = o.experts.grad().to_host();
  for (size_t row = 0; row < B * T; ++row)
    for (size_t k = 0; k < K; ++k) {
      double norm = 0;
      for (size_t f = 0; f < F; ++f) norm += std::fabs(dye[(row * K + k) * F + f]);
      INFO("frame " << row << " expert " << k << " chosen " << choice[row]);
      if ((int)k == choice[row])
        CHECK(norm > 0);
      else
        CHECK(norm == 0);
    }
  // Each expert's output bias gradient is the sum of dy over its frames only.
  const Param* b_out = nullptr;
  for (const auto& p : m.experts.params())
    if (p->name == "moe.experts.output_layer.bias") b_out = p.get();
  REQUIRE(b_out);
  auto grads = m.experts.grads().to_host();
  for (size_t k = 0; k < K; ++k) {
    bool used = false;
    for (int c : choice) used |= c == (int)k;
    double norm = 0;
    for (size_t f = 0; f < F; ++f) norm += std::fabs(grads[b_out->offset + k * F + f]);
    CHECK((norm > 0) == used);
  }
  CHECK(r.grad().defined());  // the translation network gets gradients through the experts

  // Records nothing for the gating network: the tape holds the experts' closures and the
  // selection's, no more.
  Tape experts_only(d);
  m.layer->experts().forward(experts_only, r, lengths);
  Tape f_step(d);
  f_step.set_rng(1, 2);
  MixtureOutput again = m.run(f_step, r, lengths, MixtureRun{MixtureMode::sample, 0.3f, {}});
  CHECK(f_step.size() == experts_only.size() + 1);
  // Same (seed, step): the same choice; another step draws again.
  CHECK(again.choice.to_host_i32() == choice);
  Tape other(d);
  other.set_rng(1, 3);
  other.set_recording(false);
  CHECK(m.run(other, r, lengths, MixtureRun{MixtureMode::sample, 0.3f, {}}).choice.to_host_i32() != choice);
}

TEST_CASE("G step: experts and translation frozen, only the gating network gets gradients", "[moe]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 5, dr = 6, F = 4;
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8), F, 51);
  HostRng rng(11);
  Var r = Var::constant(Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr)));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {5, 2});
  m.experts.set_requires_grad(false);
  m.experts.zero_grad();
  m.gating.zero_grad();
  Tape tape(d);
  MixtureOutput o = m.run(tape, r, lengths, MixtureRun{});
  CHECK_FALSE(o.experts.requires_grad());
  CHECK(o.alpha.requires_grad());
  Var loss = add(tape, sum_all(tape, mul(tape, o.y, o.y)), m.gate_weighted(tape, o.alpha, lengths));
  tape.backward(loss);
  for (float g : m.experts.grads().to_host()) REQUIRE(g == 0.0f);
  double norm = 0;
  for (float g : m.gating.grads().to_host()) norm += std::fabs(g);
  CHECK(norm > 0);
}

TEST_CASE("KV-cached steps equal full-prefix recomputation", "[moe]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 6, dr = 6, F = 5;
  for (bool pe : {false, true}) {
    INFO("positional_encoding " << pe);
    Mixture m(mixture_yaml(K, dr, 8, 2, 2, 12, pe), F, 61);
    HostRng rng(12);
    std::vector<float> r = rng.uniform_vector(B * T * dr);
    Tape tape(d);
    tape.set_training(false);
    tape.set_recording(false);
    std::unique_ptr<StepState> cache = m.layer->start(d, B, T);
    for (size_t t = 0; t < T; ++t) {
      std::vector<float> frame, prefix;
      for (size_t b = 0; b < B; ++b) {
        frame.insert(frame.end(), r.begin() + (b * T + t) * dr, r.begin() + (b * T + t + 1) * dr);
        prefix.insert(prefix.end(), r.begin() + b * T * dr, r.begin() + (b * T + t + 1) * dr);
      }
      MixtureOutput s =
          m.step(tape, Var::constant(Tensor::from_host(d, {B, 1, dr}, frame)), cache.get(), MixtureRun{});
      Tensor len = Tensor::from_host_i32(d, {B}, std::vector<int32_t>(B, (int32_t)(t + 1)));
      MixtureOutput full =
          m.run(tape, Var::constant(Tensor::from_host(d, {B, t + 1, dr}, prefix)), len, MixtureRun{});
      auto last = [&](const Var& v, size_t C) {
        auto all = v.value().to_host();
        std::vector<float> out;
        for (size_t b = 0; b < B; ++b)
          out.insert(out.end(), all.begin() + (b * (t + 1) + t) * C, all.begin() + (b * (t + 1) + t + 1) * C);
        return out;
      };
      for (auto [name, sv, fv] :
           {std::tuple{"y", s.y.value().to_host(), last(full.y, F)},
            std::tuple{"alpha", s.alpha.value().to_host(), last(full.alpha, K)},
            std::tuple{"experts", s.experts.value().to_host(), last(full.experts, K * F)}}) {
        CloseReport rep = require_close(sv, fv, 1e-5, 1e-5);
        INFO("t " << t << " " << name << ": " << rep.message);
        CHECK(rep.ok);
      }
    }
  }
}

TEST_CASE("masked experts get alpha 0 and are never chosen, options are validated", "[moe]") {
  Device& d = test_device();
  const size_t K = 4, B = 2, T = 5, dr = 6, F = 3;
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8), F, 71);
  HostRng rng(13);
  Var r = Var::constant(Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr)));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {5, 5});
  Tape tape(d);
  tape.set_recording(false);
  // eps = 1: sample mode's draw and the blend weights ignore alpha, and still skip experts 1, 2.
  for (auto [mode, eps] : {std::pair{MixtureMode::blend, 0.0f}, std::pair{MixtureMode::argmax, 0.0f},
                           std::pair{MixtureMode::sample, 0.0f}, std::pair{MixtureMode::sample, 1.0f}}) {
    INFO(mixture_mode_name(mode) << " eps " << eps);
    MixtureOutput o = m.run(tape, r, lengths, MixtureRun{mode, eps, {1, 2}});
    auto a = o.alpha.value().to_host();
    for (size_t row = 0; row < B * T; ++row) {
      CHECK(a[row * K + 1] == 0.0f);
      CHECK(a[row * K + 2] == 0.0f);
      CHECK(a[row * K + 0] + a[row * K + 3] == Approx(1.0f));
    }
    if (mode != MixtureMode::blend)
      for (int c : o.choice.to_host_i32()) CHECK((c == 0 || c == 3));
  }
  auto parse = [](const std::string& extra, const std::string& net_extra = "") {
    std::string y = mixture_yaml(4, 6, 8, 1, 2, 8, false, extra);
    if (!net_extra.empty()) y += net_extra;
    return MotionPrimitives::Options::from_yaml(ConfigNode::load_string(y, "m.yaml").section("mixture"));
  };
  CHECK(parse("  mode: sample\n  epsilon: 0.5\n").mode == MixtureMode::sample);
  CHECK(parse("  masked_experts: [0, 3]\n").masked_experts.size() == 2);
  CHECK_THROWS_AS(parse("  mode: soft\n"), ConfigError);
  CHECK_THROWS_AS(parse("  bogus: 1\n"), ConfigError);
  CHECK_THROWS_AS(parse("  masked_experts: [4]\n"), ConfigError);
  CHECK_THROWS_AS(parse("  epsilon: 2\n"), ConfigError);
  // Inside gating: the network reads its own section when it is built.
  CHECK_THROWS_WITH(Mixture(mixture_yaml(4, 6, 8, 1, 2, 8) + "    bogus: 1\n"),
                    Catch::Contains("key 'mixture.gating.bogus': unknown key"));
  ParamGroups groups;
  LayerBuild build{&groups, &groups.get("main"), 0, 0, 151};
  auto root = ConfigNode::load_string(mixture_yaml(2, 6, 4, 1, 2, 8), "m.yaml");
  auto layer = build_layer_as<PoseHead>(root.section("mixture"), {6}, build, "moe");
  CHECK(layer->type() == "motion_primitives");
  // The experts in the build's group, the gating network in its own ("gating" by default).
  CHECK(groups.get("main").count() + groups.get("gating").count() == layer->param_count());
  CHECK(groups.get("gating").count() > 0);
}

TEST_CASE(
    "the mixture's blend honours epsilon over the unmasked experts; eps = 0 is the plain blend, bit for bit",
    "[moe]") {
  Device& d = test_device();
  const size_t K = 4, B = 2, T = 5, dr = 6, F = 3;
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8), F, 73);
  HostRng rng(16);
  Var r = Var::constant(Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr)));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {5, 3});
  // eps = 0: no mixing op on the tape, and the frames are moe_blend of alpha itself.
  Tape plain(d);
  MixtureOutput o0 = m.run(plain, r, lengths, MixtureRun{MixtureMode::blend, 0.0f, {}});
  const size_t plain_closures = plain.size();
  CHECK(o0.y.value().to_host() == moe_blend(plain, o0.experts, o0.alpha, F).value().to_host());
  Tape mixed(d);
  m.run(mixed, r, lengths, MixtureRun{MixtureMode::blend, 0.3f, {}});
  CHECK(mixed.size() == plain_closures + 1);  // the one mix_uniform closure

  for (float eps : {0.3f, 1.0f}) {
    INFO("eps " << eps);
    Tape tape(d);
    tape.set_recording(false);
    MixtureOutput o = m.run(tape, r, lengths, MixtureRun{MixtureMode::blend, eps, {1, 2}});
    // "alpha" stays the gating softmax: the same as without epsilon.
    CHECK(o.alpha.value().to_host() ==
          m.run(tape, r, lengths, MixtureRun{MixtureMode::blend, 0.0f, {1, 2}}).alpha.value().to_host());
    auto a = o.alpha.value().to_host(), ye = o.experts.value().to_host(), y = o.y.value().to_host();
    for (size_t row = 0; row < B * T; ++row)
      for (size_t f = 0; f < F; ++f) {
        double s = 0;
        for (size_t k : {0, 3}) s += ((1.0 - eps) * a[row * K + k] + eps / 2.0) * ye[(row * K + k) * F + f];
        CHECK(y[row * F + f] == Approx(s).margin(1e-6));  // experts 1 and 2 weigh nothing
      }
  }
}

TEST_CASE("balance and variance read a second gating pass on a constant r when r records gradients",
          "[moe]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 5, dr = 6, F = 4;
  // Gating dropout 0.3 in training mode: the second pass must replay the first one's masks.
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8) + "    dropout: 0.3\n", F, 81);
  HostRng rng(17);
  Tensor rv = Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {5, 4});
  Tensor w = Tensor::from_host(d, {B, T, F}, rng.uniform_vector(B * T * F));

  Tape one(d);  // r constant (a frozen translation network): one gating pass
  one.set_rng(3, 4);
  MixtureOutput single = m.run(one, Var::constant(rv), lengths, MixtureRun{});
  CHECK_FALSE(m.out.has("alpha_regularised"));
  const size_t one_closures = one.size();
  const uint32_t one_next_op = one.next_rng_op();

  Tape two(d);  // r records gradients (the translation network trains): two passes
  two.set_rng(3, 4);
  MixtureOutput both = m.run(two, Var::with_grad(rv), lengths, MixtureRun{});
  REQUIRE(m.out.has("alpha_regularised"));
  const Var reg = m.out.get("alpha_regularised");
  CHECK(reg.requires_grad());
  CHECK(reg.value().to_host() == both.alpha.value().to_host());  // same dropout masks
  CHECK(both.alpha.value().to_host() == single.alpha.value().to_host());
  CHECK(two.next_rng_op() == one_next_op);  // later random ops keep their keys
  Tape gating_only(d);
  gating_only.set_rng(3, 4);
  m.layer->gating().forward(gating_only, Var::constant(rv), lengths);
  // One more GN pass, its softmax and the optional_output guard.
  CHECK(two.size() == one_closures + gating_only.size() + 2);
  Tape eval(d);
  eval.set_training(false);
  CHECK(m.run(eval, Var::constant(rv), lengths, MixtureRun{}).alpha.value().to_host() !=
        single.alpha.value().to_host());  // dropout is really on in the passes above

  // No second pass where alpha gets no gradient: frozen gating, sample and argmax modes.
  Var r = Var::with_grad(rv);
  for (MixtureMode mode : {MixtureMode::sample, MixtureMode::argmax}) {
    Tape t(d);
    m.run(t, r, lengths, MixtureRun{mode, 0.0f, {}});
    CHECK_FALSE(m.out.has("alpha_regularised"));
  }
  m.gating.set_requires_grad(false);
  Tape frozen(d);
  m.run(frozen, r, lengths, MixtureRun{});
  CHECK_FALSE(m.out.has("alpha_regularised"));
  m.gating.set_requires_grad(true);

  // The regression's gradient into r still goes through the gating network (not detached):
  // central differences of sum(w * frames) in r, which moves alpha as well as the experts. No
  // loss reads "alpha_regularised" here: its pass gets zeros (optional_output).
  Mixture det(mixture_yaml(K, dr, 8, 1, 2, 8), F, 83);
  fd_check(
      {{B, T, dr}}, {rv.to_host()},
      [&](Tape& t, const std::vector<Var>& v) {
        Outputs o;
        det.layer->forward(t, v[0], lengths, MixtureRun{}, o);
        return sum_all(t, mul(t, o.get("frames"), Var::constant(w)));
      },
      5e-3f, 2e-2, 2e-3, 3);
  // And the losses on alpha give r exactly nothing, while the gating network gets gradients.
  det.experts.zero_grad();
  det.gating.zero_grad();
  Tape t(d);
  t.set_training(false);
  Var rg = Var::with_grad(rv);
  Outputs o;
  det.layer->forward(t, rg, lengths, MixtureRun{}, o);
  LossTerms terms;
  LossTargets targets;
  targets.frames = Tensor::zeros(d, {B, T, F});
  targets.lengths = lengths;
  det.layer->losses(t, o, targets, terms);
  REQUIRE(terms.size() == 3);
  // The regression weighted 0 (the blend's closure needs the frames' gradient): exact zeros.
  t.backward(add(t, scale(t, terms[0].second, 0.0f), add(t, terms[1].second, terms[2].second)));
  for (float g : rg.grad().to_host()) REQUIRE(g == 0.0f);
  double norm = 0;
  for (float g : det.gating.grads().to_host()) norm += std::fabs(g);
  CHECK(norm > 0);
}

TEST_CASE("sample mode with a masked expert: its parameters get exactly no gradient, the chosen ones do",
          "[moe]") {
  Device& d = test_device();
  const size_t K = 3, B = 2, T = 6, dr = 6, F = 4;
  Mixture m(mixture_yaml(K, dr, 8, 1, 2, 8), F, 91);
  HostRng rng(18);
  Var r = Var::with_grad(Tensor::from_host(d, {B, T, dr}, rng.uniform_vector(B * T * dr)));
  Tensor lengths = Tensor::from_host_i32(d, {B}, {6, 5});
  m.gating.set_requires_grad(false);  // an F step
  m.experts.zero_grad();
  Tape tape(d);
  tape.set_rng(7, 1);
  // eps = 1: the draw ignores alpha, and still must not pick masked expert 1.
  MixtureOutput o = m.run(tape, r, lengths, MixtureRun{MixtureMode::sample, 1.0f, {1}});
  auto choice = o.choice.to_host_i32();
  std::vector<size_t> uses(K, 0);
  for (int c : choice) ++uses[(size_t)c];
  REQUIRE(uses[1] == 0);
  REQUIRE(uses[0] > 0);
  REQUIRE(uses[2] > 0);
  tape.backward(sum_all(tape, mul(tape, o.y, o.y)));
  // Every expert parameter is stacked [K, ...]: expert k's slice is the k-th of K equal parts.
  auto grads = m.experts.grads().to_host();
  std::vector<double> norm(K, 0);
  size_t zeros_checked = 0;
  for (const auto& p : m.experts.params()) {
    REQUIRE(p->shape[0] == K);
    const size_t n = shape_numel(p->shape) / K;
    for (size_t k = 0; k < K; ++k)
      for (size_t i = 0; i < n; ++i) {
        const float g = grads[p->offset + k * n + i];
        norm[k] += std::fabs(g);
        if (k == 1) {
          INFO(p->name << " element " << i);
          REQUIRE(g == 0.0f);
          ++zeros_checked;
        }
      }
  }
  CHECK(zeros_checked == m.experts.count() / K);
  CHECK(norm[0] > 0);
  CHECK(norm[2] > 0);
}

namespace {

// A translation network (1 layer, d 8) with a 3-expert mixture pose head and no aux head.
std::string tiny_momp_yaml() {
  const std::string stack =
      "    num_layers: 1\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n    dropout: 0.0\n";
  const std::string net =
      "      hidden_size: 8\n      num_layers: 1\n      num_heads: 2\n      ff_size: 12\n";
  return "model:\n  type: pose_model\n  gaussian_noise: false\n  encoder:\n    type: transformer_encoder\n" +
         stack + "  decoder:\n    type: transformer_decoder\n" + stack +
         "  pose_head:\n    type: motion_primitives\n    num_experts: 3\n    expert:\n" + net +
         "    gating:\n" + net;
}

double abs_sum(const std::vector<float>& v, size_t begin, size_t end) {
  double s = 0;
  for (size_t i = begin; i < end; ++i) s += std::fabs(v[i]);
  return s;
}

}  // namespace

TEST_CASE("joint step: balance and variance reach the gating network only, the regression everything",
          "[moe][models]") {
  Device& d = test_device();
  auto root = ConfigNode::load_string(tiny_momp_yaml(), "tiny_momp.yaml");
  BuiltModel built = build_model(root.section("model"), {9, 0, 151}, &d, 5);
  Model& model = *built.model;
  ParamGroup& main = built.groups->get("main");  // translation network and experts
  ParamGroup& gating = built.groups->get("gating");
  const size_t B = 2, S = 4, T = 5;
  HostRng rng(19);
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(d, {B, S}, {4, 5, 6, 3, 7, 8, 3, 1});
  batch.src_lengths = Tensor::from_host_i32(d, {B}, {4, 3});
  batch.trg_input = Tensor::from_host(d, {B, T, 151}, rng.uniform_vector(B * T * 151, -0.5, 0.5));
  batch.trg_lengths = Tensor::from_host_i32(d, {B}, {5, 3});
  LossTargets targets;
  targets.frames = Tensor::from_host(d, {B, T, 151}, rng.uniform_vector(B * T * 151, -0.5, 0.5));
  targets.lengths = batch.trg_lengths;

  // Backward of w_A regression + w_B balance + w_V variance; returns (main, gating) gradients.
  // A weight of 0 adds exact zeros (the blend's closure needs the frames' gradient, so no term
  // is left out).
  auto grads = [&](float w_reg, float w_gate) {
    main.zero_grad();
    gating.zero_grad();
    Tape tape(d);
    tape.set_training(false);
    Outputs out = model.forward(tape, batch, model.default_run());
    CHECK(out.has("alpha_regularised") == main.requires_grad());
    LossTerms terms = model.losses(tape, out, targets);
    Var total;
    for (const auto& [name, term] : terms) {
      Var weighted = scale(tape, term, name == "regression" ? w_reg : w_gate);
      total = total.defined() ? add(tape, total, weighted) : weighted;
    }
    tape.backward(total);
    return std::pair{main.grads().to_host(), gating.grads().to_host()};
  };
  size_t translation_end = 0;  // the translation network's params come before the experts'
  for (const auto& p : main.params())
    if (p->name.rfind("pose_head.", 0) != 0)
      translation_end = std::max(translation_end, p->offset + shape_numel(p->shape));
  REQUIRE(translation_end > 0);
  for (const auto& p : main.params())
    if (p->name.rfind("pose_head.", 0) == 0) REQUIRE(p->offset >= translation_end);

  auto [main_gate, gating_gate] = grads(0.0f, 1.0f);
  for (size_t i = 0; i < main_gate.size(); ++i) {
    INFO("main group element " << i);
    REQUIRE(main_gate[i] == 0.0f);  // translation network and experts: exactly nothing
  }
  CHECK(abs_sum(gating_gate, 0, gating_gate.size()) > 0);

  auto [main_reg, gating_reg] = grads(1.0f, 0.0f);
  CHECK(abs_sum(main_reg, 0, translation_end) > 0);
  CHECK(abs_sum(main_reg, translation_end, main_reg.size()) > 0);
  CHECK(abs_sum(gating_reg, 0, gating_reg.size()) > 0);

  // Two passes are exact: the gating gradient of L_B + L_V equals that of a G step (translation
  // and experts frozen, r a constant, one pass), bit for bit.
  main.set_requires_grad(false);
  auto [main_g, gating_g] = grads(0.0f, 1.0f);
  main.set_requires_grad(true);
  CHECK(gating_g == gating_gate);
}

// The grouped pre-norm (each group its own gain and bias) left to the grouped products in a
// decoding step: the bits of grouped_layer_norm then grouped_linear, and only a grouped product
// takes it.
TEST_CASE("grouped_pre_norm in the grouped products equals grouped_layer_norm then the product", "[moe]") {
  Device& d = test_device();
  const size_t G = 3, in = 24, out = 10, B = 2;
  HostRng rng(17);
  Var gain = Var::constant(Tensor::from_host(d, {G, in}, rng.uniform_vector(G * in, 0.5, 1.5)));
  Var beta = Var::constant(Tensor::from_host(d, {G, in}, rng.uniform_vector(G * in)));
  Var w = Var::constant(Tensor::from_host(d, {G, out, in}, rng.uniform_vector(G * out * in)));
  Var b = Var::constant(Tensor::from_host(d, {G, out}, rng.uniform_vector(G * out)));
  Var x = Var::constant(Tensor::from_host(d, {B, 1, G * in}, rng.uniform_vector(B * G * in, -2.0, 3.0)));
  Tape tape(d);
  tape.set_recording(false);
  const PreNormed deferred = grouped_pre_norm(tape, x, gain, beta);
  REQUIRE(deferred.norm);
  const Var xn = grouped_layer_norm(tape, x, gain, beta);
  CHECK(grouped_linear(tape, deferred, w, &b, false).value().to_host() ==
        grouped_linear(tape, xn, w, &b, false).value().to_host());
  const QueryKeyValue wp = self_attention_slab(d, {G, out, in}), bp = self_attention_slab(d, {G, out});
  wp.q.copy_from_host(w.value().to_host()), wp.k.copy_from_host(rng.uniform_vector(G * out * in));
  wp.v.copy_from_host(rng.uniform_vector(G * out * in));
  bp.q.copy_from_host(b.value().to_host()), bp.k.copy_from_host(rng.uniform_vector(G * out));
  bp.v.copy_from_host(rng.uniform_vector(G * out));
  const QueryKeyValue c1 = self_attention_slab(d, {B, 5, G * out}),
                      c2 = self_attention_slab(d, {B, 5, G * out});
  grouped_linear_qkv_into_slab(deferred, wp, bp, c1, 2);
  grouped_linear_qkv_into_slab(xn, wp, bp, c2, 2);
  CHECK(c1.q.to_host() == c2.q.to_host());
  CHECK(c1.k.to_host() == c2.k.to_host());
  CHECK(c1.v.to_host() == c2.v.to_host());
  CHECK_THROWS_AS(linear(tape, deferred, Var::constant(Tensor::zeros(d, {out, G * in}))), ShapeError);
  CHECK_THROWS_AS(grouped_linear(tape, deferred, w, &b, true), ShapeError);  // a shared input
}
