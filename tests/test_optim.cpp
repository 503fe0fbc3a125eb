// Optimizers: op cases, then the Adam class over several steps against a double host
// reference (coupled and decoupled weight decay, clipping active and inactive, a frozen group,
// per-group learning rates), the device gradient norm against a host one, no host waits or
// rebuilds per step, and the NaN/Inf flag in a training-like step.
#include <cmath>
#include <cstring>
#include <limits>

#include <nlohmann/json.hpp>

#include "core/losses.hpp"
#include "core/optim.hpp"
#include "tests/opcase_test.hpp"

using namespace momp;
using momp::test::test_device;

MOMP_OPCASE_TEST("adam")
MOMP_OPCASE_TEST("grad_norm")
MOMP_OPCASE_TEST("nonfinite_flag")

namespace {

// Double mirror of Adam over flat groups (PyTorch's formulas).
struct HostAdam {
  AdamConfig cfg;
  std::vector<double> lr, wd;
  std::vector<std::vector<double>> p, m, v;
  std::vector<uint64_t> steps;
  double last_norm = 0;

  void step(const std::vector<std::vector<double>>& grads, const std::vector<bool>& active) {
    double ss = 0;
    for (size_t gi = 0; gi < p.size(); ++gi)
      if (active[gi])
        for (double g : grads[gi]) ss += g * g;
    last_norm = std::sqrt(ss);
    double clip = cfg.clip_norm > 0 ? std::min(1.0, cfg.clip_norm / (last_norm + 1e-6)) : 1.0;
    for (size_t gi = 0; gi < p.size(); ++gi) {
      if (!active[gi]) continue;
      const uint64_t t = ++steps[gi];
      const double bc1 = 1 - std::pow(cfg.beta1, (double)t), bc2 = 1 - std::pow(cfg.beta2, (double)t);
      const bool w = cfg.variant == AdamVariant::adamw;
      for (size_t i = 0; i < p[gi].size(); ++i) {
        double x = p[gi][i], g = grads[gi][i] * clip + (w ? 0.0 : wd[gi] * x);
        m[gi][i] = cfg.beta1 * m[gi][i] + (1 - cfg.beta1) * g;
        v[gi][i] = cfg.beta2 * v[gi][i] + (1 - cfg.beta2) * g * g;
        if (w) x *= 1 - lr[gi] * wd[gi];
        p[gi][i] = x - lr[gi] / bc1 * m[gi][i] / (std::sqrt(v[gi][i]) / std::sqrt(bc2) + cfg.eps);
      }
    }
  }
};

struct Scenario {
  AdamConfig cfg;
  std::vector<double> lrs = {1e-3, 1e-4};  // PT's lr; MOMP's gating lr (docs/model.md)
  double grad_scale = 1.0;
  std::vector<std::vector<bool>> active;  // per step, per group
};

struct Outcome {
  CloseReport report;
  std::vector<uint64_t> device_steps;
  double host_norm = 0, device_norm = 0;
};

Outcome run_scenario(const Scenario& sc) {
  Device& d = test_device();
  ParamGroup main("main"), gate("gating");
  main.add("w", {9, 13}, Init::xavier_uniform);
  main.add("b", {9}, Init::normal_001);
  gate.add("w", {5, 7}, Init::xavier_uniform);
  main.finalize(d, 27);
  gate.finalize(d, 27);
  std::vector<ParamGroup*> groups = {&main, &gate};
  Adam adam(d, groups, sc.cfg);
  adam.set_lr("main", sc.lrs[0]);
  adam.set_lr("gating", sc.lrs[1]);

  HostAdam ref;
  ref.cfg = sc.cfg;
  ref.lr = sc.lrs;
  ref.wd = {sc.cfg.weight_decay, sc.cfg.weight_decay};
  for (ParamGroup* g : groups) {
    auto vals = g->values().to_host();
    ref.p.emplace_back(vals.begin(), vals.end());
    ref.m.emplace_back(vals.size(), 0.0);
    ref.v.emplace_back(vals.size(), 0.0);
    ref.steps.push_back(0);
  }
  HostRng rng(99);
  for (const auto& act : sc.active) {
    std::vector<std::vector<double>> grads;
    for (size_t gi = 0; gi < groups.size(); ++gi) {
      ParamGroup& g = *groups[gi];
      std::vector<float> host(g.grads().numel(), 0.0f);  // padding stays zero
      for (const auto& p : g.params())
        for (size_t i = 0; i < shape_numel(p->shape); ++i)
          host[p->offset + i] = (float)(sc.grad_scale * rng.uniform(-1, 1));
      g.grads().copy_from_host(host);  // what a backward pass would have accumulated
      grads.emplace_back(host.begin(), host.end());
      g.set_requires_grad(act[gi]);
    }
    adam.step();
    ref.step(grads, act);
  }
  Outcome out;
  std::vector<CloseReport> reports;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    const std::string n = groups[gi]->name();
    // About 2 ulps of |p| per step (decay, update) over <= 6 steps; updates of ~lr carry a
    // relative 1e-6 (the float clip factor), far below that. m and v carry the clip factor's
    // relative error directly.
    reports.push_back(require_close(groups[gi]->values().to_host(), ref.p[gi], 1e-6, 1e-8, n + ".values"));
    reports.push_back(
        require_close(groups[gi]->adam_m().to_host(), ref.m[gi], 1e-5, 1e-8 * sc.grad_scale, n + ".m"));
    reports.push_back(require_close(groups[gi]->adam_v().to_host(), ref.v[gi], 1e-5,
                                    1e-12 * sc.grad_scale * sc.grad_scale, n + ".v"));
    out.device_steps.push_back(adam.state().groups[gi].step);
  }
  out.report = merge(reports);
  out.host_norm = ref.last_norm;
  if (adam.computes_norm()) out.device_norm = adam.grad_norm().to_host()[0];
  return out;
}

std::vector<std::vector<bool>> all_active(size_t steps) {
  return std::vector<std::vector<bool>>(steps, {true, true});
}

}  // namespace

TEST_CASE("Adam with coupled L2 weight decay matches a double reference over several steps", "[optim]") {
  Scenario sc;
  sc.cfg.variant = AdamVariant::adam;
  sc.cfg.beta2 = 0.998;  // the back-translation evaluator's Adam (SLT's sign.yaml)
  sc.cfg.weight_decay = 1e-3;
  sc.cfg.clip_norm = 1e3;  // clipping on but inactive (the norm is ~8)
  sc.active = all_active(6);
  Outcome o = run_scenario(sc);
  INFO(o.report.message);
  CHECK(o.report.ok);
  CHECK(o.device_steps == std::vector<uint64_t>{6, 6});
  CHECK(o.host_norm < 1e3);
}

TEST_CASE("AdamW with active clipping and per-group learning rates matches the reference", "[optim]") {
  Scenario sc;
  sc.cfg.variant = AdamVariant::adamw;
  sc.cfg.weight_decay = 0.1;
  sc.cfg.clip_norm = 5.0;  // PT's value; the gradients below have a norm of ~80
  sc.grad_scale = 10.0;
  sc.lrs = {3e-3, 7e-4};
  sc.active = all_active(5);
  Outcome o = run_scenario(sc);
  INFO(o.report.message);
  CHECK(o.report.ok);
  CHECK(o.host_norm > 5.0);
  // Clipping on: the device norm of the last step, before clipping, as the host's.
  CHECK(o.device_norm == Approx(o.host_norm).epsilon(1e-5));
}

TEST_CASE("a frozen group is not stepped, keeps its count, and is left out of the norm", "[optim]") {
  Scenario sc;
  sc.cfg.clip_norm = 2.0;  // active: the norm couples the groups, so a wrong set shows
  sc.active = {{true, true}, {true, false}, {true, false}, {false, true}, {true, true}, {true, false}};
  Outcome o = run_scenario(sc);
  INFO(o.report.message);
  CHECK(o.report.ok);
  CHECK(o.device_steps == std::vector<uint64_t>{5, 3});
  // The last step had only "main" active: the norm is over its gradients alone.
  CHECK(o.device_norm == Approx(o.host_norm).epsilon(1e-5));
}

TEST_CASE("Adam without clipping matches the reference, tracking the norm is optional", "[optim]") {
  Scenario sc;
  sc.cfg.track_grad_norm = true;
  sc.active = all_active(3);
  Outcome o = run_scenario(sc);
  INFO(o.report.message);
  CHECK(o.report.ok);
  CHECK(o.device_norm == Approx(o.host_norm).epsilon(1e-5));
}

TEST_CASE("an optimizer step neither waits nor rebuilds when the learning rate changes", "[optim]") {
  Device& d = test_device();
  ParamGroup g("main");
  g.add("w", {100, 33}, Init::xavier_uniform);
  g.finalize(d, 1);
  AdamConfig cfg;
  cfg.clip_norm = 5.0;
  Adam adam(d, {&g}, cfg);
  adam.step();  // builds (or finds) the programs
  d.finish();
  auto before = d.counters();
  for (int i = 0; i < 3; ++i) {
    adam.set_lr(1e-3 * (i + 2));
    adam.step();
  }
  CHECK(d.counters().host_syncs == before.host_syncs);
  CHECK(d.counters().program_builds == before.program_builds);
  CHECK(d.counters().launches - before.launches == 3 * 3);  // sumsq, combine, adam per step
  CHECK(adam.state().groups[0].step == 4);
  CHECK(adam.lr("main") == 4e-3);
  CHECK_THROWS(adam.set_lr("nope", 1.0));
}

TEST_CASE("the gradient norm is bit-identical across runs", "[optim][determinism]") {
  Device& d = test_device();
  HostRng rng(4);
  std::vector<float> g = rng.uniform_vector(100003);
  Tensor t = Tensor::from_host(d, {g.size()}, g);
  Tensor partial = Tensor::empty(d, {kGradNormParts}), norm = Tensor::empty(d, {1}),
         factor = Tensor::empty(d, {1});
  float first = 0;
  for (int run = 0; run < 3; ++run) {
    sumsq_partials(t, partial);
    grad_norm_final(partial, 5.0, norm, factor);
    float v = norm.to_host()[0];
    if (run == 0) first = v;
    CHECK(std::memcmp(&v, &first, 4) == 0);
  }
  double ss = 0;
  for (float x : g) ss += (double)x * x;
  CHECK(first == Approx(std::sqrt(ss)).epsilon(1e-5));
  CHECK(factor.to_host()[0] == Approx(5.0 / (std::sqrt(ss) + 1e-6)).epsilon(1e-5));
}

TEST_CASE("the NaN flag records the first bad step of a training-like loop", "[optim]") {
  Device& d = test_device();
  ParamGroup g("main");
  Param* w = g.add("w", {2, 3, 4}, Init::xavier_uniform);
  g.finalize(d, 2);
  AdamConfig cfg;
  cfg.clip_norm = 5.0;
  Adam adam(d, {&g}, cfg);
  NonFiniteFlag flag(d);
  HostRng rng(8);
  for (int step = 0; step < 6; ++step) {
    std::vector<float> y = rng.uniform_vector(24);
    if (step == 3) y[5] = std::numeric_limits<float>::infinity();  // a corrupt target
    Tape tape(d);
    adam.zero_grad();
    Var loss = reg_loss(tape, w->var, Tensor::from_host(d, {2, 3, 4}, y));
    tape.backward(loss);
    adam.step();
    flag.check(step, loss.value(), &adam.grad_norm());
  }
  NonFiniteFlag::Report r = flag.read();
  CHECK(r.first_bad_step == 3);
  CHECK(r.step == 5);
  CHECK(!std::isfinite(r.loss));  // the parameters went NaN at step 3 and stay so
  flag.reset();
  CHECK(flag.read().first_bad_step == -1);
}

TEST_CASE("optimizer state round-trips and names are checked", "[optim]") {
  Device& d = test_device();
  ParamGroup a("main"), b("gating");
  a.add("w", {3}, Init::ones);
  b.add("w", {3}, Init::ones);
  a.finalize(d, 1);
  b.finalize(d, 1);
  Adam adam(d, {&a, &b});
  adam.step();
  OptimState s = adam.state();
  CHECK(s.groups[0].step == 1);
  s.groups[1].lr = 1e-4;
  s.groups[1].step = 7;
  adam.load_state(s);
  CHECK(adam.lr("gating") == 1e-4);
  CHECK(adam.state().groups[1].step == 7);
  // Checkpoint metadata: doubles round-trip exactly.
  s.groups[0].lr = 0.7 * 0.7 * 1e-3;  // a plateau-reduced lr, not a short decimal
  OptimState back = optim_state_from_json(nlohmann::json::parse(to_json(s).dump()));
  CHECK(back.groups[0].lr == s.groups[0].lr);
  CHECK(back.groups[1].step == 7);
  CHECK(back.config.beta2 == s.config.beta2);
  CHECK(back.config.variant == s.config.variant);
  nlohmann::json broken = to_json(s);
  broken["groups"][1].erase("step");
  CHECK_THROWS_AS(optim_state_from_json(broken), ConfigError);
  OptimState bad = s;
  bad.groups[0].name = "other";
  CHECK_THROWS(adam.load_state(bad));
  CHECK_THROWS(Adam(d, {&a, &a}));
  CHECK_THROWS_AS(parse_adam_variant("sgd"), ConfigError);
  CHECK(parse_adam_variant("adamw") == AdamVariant::adamw);
}
