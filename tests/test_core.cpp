// Core runtime: device, program cache, errors, pool, tensors, harness self-checks.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <unistd.h>

#include "core/attention.hpp"
#include "core/basic_ops.hpp"
#include "core/gemm.hpp"
#include "core/config.hpp"
#include "core/kernel_source.hpp"
#include "experiments/bench/peak.hpp"
#include "tests/support/opcase.hpp"
#include "tests/test_device.hpp"

using namespace momp;
using momp::test::test_device;

TEST_CASE("device opens and reports itself", "[core]") {
  Device& d = test_device();
  CHECK(!d.info().name.empty());
  CHECK(d.info().compute_units >= 1);
  CHECK(d.info().summary().find(d.info().name) != std::string::npos);
  CHECK(!Device::list().empty());
}

TEST_CASE("unknown device spec names it", "[core]") {
  try {
    Device::open("no-such-device-xyz");
    FAIL("expected DeviceError");
  } catch (const DeviceError& e) {
    CHECK(std::string(e.what()).find("no-such-device-xyz") != std::string::npos);
  }
}

TEST_CASE("a second identical kernel request is a program cache hit", "[core]") {
  Device& d = test_device();
  KernelOptions opts;
  opts.def("MOMP_TEST_CACHE_KEY", 17);  // a key no other test builds
  auto before = d.counters();
  d.kernel("elementwise", "add", opts);
  auto mid = d.counters();
  CHECK(mid.program_builds == before.program_builds + 1);
  d.kernel("elementwise", "add", opts);
  d.kernel("elementwise", "mul", opts);  // same program, other kernel: no rebuild
  auto after = d.counters();
  CHECK(after.program_builds == mid.program_builds);
  CHECK(after.program_cache_hits == mid.program_cache_hits + 2);
  opts.def("EXTRA", 1);  // different options: a new build
  d.kernel("elementwise", "add", opts);
  CHECK(d.counters().program_builds == after.program_builds + 1);
}

TEST_CASE("a kernel build failure throws BuildError with the log", "[core]") {
  Device& d = test_device();
  auto dir = std::filesystem::temp_directory_path() / "momp_test_kernels";
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "broken_for_test.cl")
      << "__kernel void k(__global float* x) { x[0] = undefined_symbol; }\n";
  setenv("MOMP_KERNEL_DIR", dir.c_str(), 1);
  try {
    d.kernel("broken_for_test", "k");
    unsetenv("MOMP_KERNEL_DIR");
    FAIL("expected BuildError");
  } catch (const BuildError& e) {
    unsetenv("MOMP_KERNEL_DIR");
    CHECK(e.program() == "broken_for_test");
    CHECK(e.log().find("undefined_symbol") != std::string::npos);
    CHECK(std::string(e.what()).find("broken_for_test") != std::string::npos);
  }
}

TEST_CASE("with MOMP_KERNEL_DIR set, a kernel missing there is an error naming dir and file", "[core]") {
  Device& d = test_device();
  // Read and build the embedded source first, so neither kernel_source's cache nor the
  // device's program cache can hide the miss below.
  d.kernel("elementwise", "add");
  const auto dir =
      std::filesystem::temp_directory_path() / ("momp_test_kernels_empty_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  struct Unset {
    ~Unset() { unsetenv("MOMP_KERNEL_DIR"); }
  } unset_at_exit;
  auto expect_error = [](const char* what, auto fn, std::vector<std::string> needles) {
    try {
      fn();
      FAIL("expected Error from " << what);
    } catch (const Error& e) {
      for (const auto& n : needles) CHECK(std::string(e.what()).find(n) != std::string::npos);
    }
  };
  setenv("MOMP_KERNEL_DIR", dir.c_str(), 1);
  expect_error("kernel_source", [] { kernel_source("elementwise"); }, {dir.string(), "elementwise.cl"});
  expect_error("Device::kernel", [&] { d.kernel("elementwise", "add"); }, {dir.string(), "elementwise.cl"});
  setenv("MOMP_KERNEL_DIR", (dir / "no_such_dir").c_str(), 1);
  expect_error("kernel_source", [] { kernel_source("elementwise"); },
               {(dir / "no_such_dir").string(), "not a directory"});
  unsetenv("MOMP_KERNEL_DIR");
  CHECK_NOTHROW(d.kernel("elementwise", "add"));  // embedded again once unset
  std::filesystem::remove_all(dir);
}

TEST_CASE("an unknown kernel source lists the known ones", "[core]") {
  try {
    kernel_source("no_such_kernel");
    FAIL("expected Error");
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("elementwise") != std::string::npos);
  }
}

TEST_CASE("an unknown kernel name inside a program names both", "[core]") {
  try {
    test_device().kernel("elementwise", "no_such_function");
    FAIL("expected DeviceError");
  } catch (const DeviceError& e) {
    CHECK(std::string(e.what()).find("no_such_function") != std::string::npos);
    CHECK(std::string(e.what()).find("CL_INVALID_KERNEL_NAME") != std::string::npos);
  }
}

TEST_CASE("the buffer pool serves a steady-state loop without new allocations", "[core]") {
  Device& d = test_device();
  auto step = [&] {
    Tensor a = Tensor::empty(d, {33, 65});
    Tensor b = Tensor::empty(d, {33, 65});
    Tensor c = Tensor::empty(d, {1000});
    add(a, b, a);
  };
  step();
  step();
  auto before = d.counters().buffer_allocations;
  for (int i = 0; i < 5; ++i) step();
  d.finish();
  CHECK(d.counters().buffer_allocations == before);
}

TEST_CASE("device transfers reject ranges outside the buffer, naming the call", "[core]") {
  Device& d = test_device();
  auto a = d.allocate(1024), b = d.allocate(1024);
  const size_t n = a->bytes();  // the pool may round up: test against the real size
  REQUIRE(b->bytes() == n);
  auto throws_naming = [](const char* call, auto fn) {
    try {
      fn();
      FAIL("expected Error from " << call);
    } catch (const Error& e) {
      CHECK(std::string(e.what()).find(call) != std::string::npos);
      CHECK(std::string(e.what()).find("past the end") != std::string::npos);
    }
  };
  std::vector<float> host(n / 4 + 1);
  // In range, up to the last byte: fine.
  CHECK_NOTHROW(d.copy(*a, 0, *b, 0, n));
  CHECK_NOTHROW(d.copy(*a, n - 4, *b, 0, 4));
  CHECK_NOTHROW(d.fill(*a, 0, n, 1.0f));
  CHECK_NOTHROW(d.fill(*a, n, 0, 1.0f));
  throws_naming("Device::copy", [&] { d.copy(*a, 4, *b, 0, n); });             // source overruns
  throws_naming("Device::copy", [&] { d.copy(*a, 0, *b, 8, n); });             // destination overruns
  throws_naming("Device::copy", [&] { d.copy(*a, n + 4, *b, 0, 0); });         // offset past the end
  throws_naming("Device::copy", [&] { d.copy(*a, SIZE_MAX - 3, *b, 0, 8); });  // would wrap
  throws_naming("Device::fill", [&] { d.fill(*a, 4, n, 0.0f); });
  throws_naming("Device::fill", [&] { d.fill(*a, n + 4, 4, 0.0f); });
  throws_naming("Device::fill", [&] { d.fill(*a, SIZE_MAX - 3, 8, 0.0f); });
  throws_naming("Device::write", [&] { d.write(*a, 4, n, host.data()); });
  throws_naming("Device::read", [&] { d.read(*a, 0, n + 4, host.data()); });
  d.finish();
}

TEST_CASE("tensor views, slices and host copies", "[core]") {
  Device& d = test_device();
  std::vector<float> v(24);
  for (size_t i = 0; i < v.size(); ++i) v[i] = (float)i;
  Tensor t = Tensor::from_host(d, {4, 6}, v);
  Tensor s = t.slice(1, 3);
  CHECK(s.shape() == Shape{2, 6});
  CHECK(s.offset() == 6);
  auto sv = s.to_host();
  CHECK(sv.front() == 6.0f);
  CHECK(sv.back() == 17.0f);
  Tensor r = t.view({2, 12});
  CHECK(r.to_host() == v);
  CHECK_THROWS_AS(t.view({5, 5}), ShapeError);
  CHECK_THROWS_AS(t.slice(3, 5), ShapeError);
  CHECK_THROWS_AS(t.copy_from_host(std::vector<float>(3)), ShapeError);
  auto syncs = d.counters().host_syncs;
  t.to_host();
  CHECK(d.counters().host_syncs == syncs + 1);
}

TEST_CASE("ops reject mismatched shapes, naming them", "[core]") {
  Device& d = test_device();
  Tensor a = Tensor::zeros(d, {3, 4}), b = Tensor::zeros(d, {4, 3});
  try {
    add(a, b, a);
    FAIL("expected ShapeError");
  } catch (const ShapeError& e) {
    CHECK(std::string(e.what()).find("[4, 3]") != std::string::npos);
  }
  CHECK_THROWS_AS(bias_add(a, Tensor::zeros(d, {3}), a), ShapeError);
}

TEST_CASE("the profile times each launch by name, and the flop counter counts GEMM and attention products",
          "[core]") {
  Device& d = test_device();
  Tensor a = Tensor::zeros(d, {6, 5}), b = Tensor::zeros(d, {5, 7}), c = Tensor::zeros(d, {6, 7});
  d.finish();
  const uint64_t flops = d.counters().flops, b_bytes = d.counters().gemm_b_bytes;
  d.set_profiling(true);
  add(c, c, c);
  add(c, c, c);
  gemm(a, b, c, false, false);
  c.fill(1.0f);
  d.set_profiling(false);
  relu(c, c);  // after profiling: not recorded
  const std::vector<ProfileEntry> profile = d.take_profile();
  std::map<std::string, uint64_t> launches;
  for (const ProfileEntry& e : profile) {
    launches[e.what] = e.launches;
    CHECK(e.ms >= 0.0);
  }
  CHECK(launches.size() == 3);
  CHECK(launches["fill"] == 1);
  CHECK(launches["gemm NN 6x7x5"] == 1);  // a GEMM is named by its transposes and shape
  for (const auto& [what, n] : launches)
    if (what != "fill" && what.rfind("gemm", 0) != 0) CHECK(n == 2);  // the two adds, by kernel name
  CHECK(d.counters().flops - flops == 2 * 6 * 7 * 5);
  CHECK(d.counters().gemm_b_bytes - b_bytes == 4 * 5 * 7);
  CHECK(d.take_profile().empty());  // taken once
  // Attention: QK^T and PV, 4 flops per (query, key) pair and head dimension; causal pairs only;
  // the backward counted as twice the forward.
  const size_t B = 2, T = 3, H = 2, dh = 4;
  Tensor q = Tensor::zeros(d, {B, T, H * dh}), out = Tensor::zeros(d, {B, T, H * dh});
  Tensor lse = Tensor::zeros(d, {B, H, T});
  AttentionOptions causal;
  causal.heads = H;
  causal.causal = true;
  const uint64_t before = d.counters().flops;
  attention_forward(q, q, q, causal, {}, out, lse);
  CHECK(d.counters().flops - before == 4 * B * H * (1 + 2 + 3) * dh);
  const uint64_t before_backward = d.counters().flops;
  attention_backward(q, q, q, out, lse, out, causal, {}, q, 0.0f, Tensor(), 0.0f, Tensor(), 0.0f);
  CHECK(d.counters().flops - before_backward == 2 * 4 * B * H * (1 + 2 + 3) * dh);
}

TEST_CASE("the peak micro-kernels copy and sum what they read", "[core]") {
  Device& d = test_device();
  const unsigned n16 = 100, chunk = 8;  // 13 work-items, the last one short
  HostRng rng(5);
  const std::vector<float> x = rng.uniform_vector(n16 * 16);
  Tensor xt = Tensor::from_host(d, {n16 * 16}, x), y = Tensor::zeros(d, {n16 * 16});
  const size_t items = (n16 + chunk - 1) / chunk;
  Tensor sums = Tensor::zeros(d, {items});
  d.kernel("peak", "copy_peak").launch(Range(items), Range(1), n16, chunk, xt, y);
  d.kernel("peak", "read_peak").launch(Range(items), Range(1), n16, chunk, xt, sums);
  CHECK(y.to_host() == x);
  const std::vector<float> got = sums.to_host();
  for (size_t i = 0; i < items; ++i) {
    double ref = 0, mag = 0;
    for (size_t j = i * chunk * 16; j < std::min<size_t>(n16, (i + 1) * chunk) * 16; ++j) {
      ref += x[j];
      mag += std::fabs(x[j]);
    }
    CHECK(std::fabs(got[i] - ref) <= 1e-5 * mag);
  }
  // fma_peak at every width it is built for: each work-item's chains of x = fma(x, a, b),
  // summed in the kernel's order.
  CHECK(fma_peak_shape(8).vector_width == 8);
  CHECK(fma_peak_shape(8).chains == 12);  // 16 ymm registers: 12 chains, a and b
  CHECK(fma_peak_shape(16).chains == 16);
  CHECK(fma_peak_shape(1).vector_width == 4);
  for (const int width : {4, 8, 16}) {
    const FmaPeakShape shape = fma_peak_shape(width);
    const size_t items = 3;
    const unsigned iters = 5;
    const float a = 0.9f, b = 0.25f;
    Tensor out = Tensor::zeros(d, {items});
    d.kernel("peak", "fma_peak", shape.options()).launch(Range(items), Range(1), iters, a, b, out);
    const std::vector<float> got = out.to_host();
    for (size_t g = 0; g < items; ++g) {
      std::vector<float> chain(shape.chains);
      for (int c = 0; c < shape.chains; ++c) {
        chain[c] = (float)g * 1e-6f + 0.01f * (float)c;
        for (unsigned i = 0; i < iters; ++i) chain[c] = std::fma(chain[c], a, b);
      }
      double lane = 0;
      for (float v : chain) lane += v;
      CHECK(std::fabs(got[g] - lane * width) <= 1e-5 * lane * width);
    }
  }
  const DevicePeaks p = measure_peaks(d, 1);
  CHECK(p.gflops > 0.0);
  CHECK(p.gbs > 0.0);
  CHECK(p.read_gbs > 0.0);
}

TEST_CASE("device memory held: real allocations count until the pool gives them back", "[core]") {
  Device& d = test_device();
  const uint64_t allocations = d.counters().buffer_allocations;
  const size_t held = d.held_bytes();
  { Tensor t = Tensor::empty(d, {3000001}); }
  if (d.counters().buffer_allocations > allocations)
    CHECK(d.held_bytes() >= held + 4 * 3000001);
  else
    CHECK(d.held_bytes() == held);  // served from the pool
  CHECK(d.peak_held_bytes() >= d.held_bytes());
  const size_t pooled = d.pooled_bytes(), before_empty = d.held_bytes();
  d.empty_pool();
  CHECK(d.held_bytes() == before_empty - pooled);
}

// An empty bucket takes the smallest pooled buffer up to twice its size (a trainer's varying
// batch lengths), never one more than twice as large, and never the wrong buffer's size.
TEST_CASE("the device pool serves a request from a pooled buffer up to twice its size", "[core]") {
  Device& d = test_device();
  d.empty_pool();
  const size_t big = 4 << 20;  // bytes: 4 MiB, a bucket of its own
  { std::shared_ptr<Storage> s = d.allocate(big); }
  REQUIRE(d.pooled_bytes() == big);
  const uint64_t allocations = d.counters().buffer_allocations;
  {
    // 2.5 MiB: another bucket, at most twice smaller: the 4 MiB buffer serves it, whole.
    std::shared_ptr<Storage> s = d.allocate(big * 5 / 8);
    CHECK(d.counters().buffer_allocations == allocations);
    CHECK(s->bytes() == big);
    CHECK(d.pooled_bytes() == 0);
    // 1 MiB while it is in use, and less than half of 4 MiB anyway: a new buffer.
    std::shared_ptr<Storage> small = d.allocate(big / 4);
    CHECK(d.counters().buffer_allocations == allocations + 1);
    CHECK(small->bytes() == big / 4);
  }
  // Both pooled again. 1.5 MiB: 1 MiB is too small and 4 MiB more than twice it: a new buffer.
  REQUIRE(d.pooled_bytes() == big + big / 4);
  {
    std::shared_ptr<Storage> s = d.allocate(big * 3 / 8);
    CHECK(s->bytes() < big);
  }
  CHECK(d.counters().buffer_allocations == allocations + 2);
  d.empty_pool();
}

TEST_CASE("launch counters count launches", "[core]") {
  Device& d = test_device();
  Tensor a = Tensor::zeros(d, {10});
  auto before = d.counters().launches;
  add(a, a, a);
  relu(a, a);
  CHECK(d.counters().launches == before + 2);
}

TEST_CASE("guard zones catch an out-of-bounds write", "[core][harness]") {
  Device& d = test_device();
  GuardedTensor g(d, {8});
  CHECK(g.check_guards().ok);
  // Write one element past the end through a wider view of the same storage.
  Tensor wide(g.tensor().storage(), g.tensor().offset(), {9}, DType::f32);
  wide.copy_from_host(std::vector<float>(9, 1.0f));
  CloseReport r = g.check_guards();
  CHECK(!r.ok);
  CHECK(r.message.find("past its end") != std::string::npos);
}

TEST_CASE("require_close reports the worst element and mismatches", "[core][harness]") {
  CloseReport ok = require_close(std::vector<float>{1, 2, 3}, std::vector<double>{1, 2, 3.0000001}, 1e-6, 0);
  CHECK(ok.ok);
  CloseReport bad = require_close(std::vector<float>{1, 2, 4}, std::vector<double>{1, 2, 3}, 1e-6, 0);
  CHECK(!bad.ok);
  CHECK(bad.worst == 2);
  CHECK(bad.mismatches == 1);
  CHECK(bad.message.find("[2] got 4") != std::string::npos);
  CHECK(!require_close(std::vector<float>{NAN}, std::vector<double>{0}, 1, 1).ok);
}

TEST_CASE("check_gradient accepts a right gradient and rejects a wrong one", "[core][harness]") {
  std::vector<double> x = {0.3, -1.2, 2.0};
  auto f = [](const std::vector<double>& v) { return v[0] * v[0] + std::sin(v[1]) + v[0] * v[2]; };
  std::vector<float> right = {float(2 * 0.3 + 2.0), float(std::cos(-1.2)), 0.3f};
  CHECK(check_gradient(right, f, x, 1e-3, 10, 1e-4, 1e-6, "f").ok);
  std::vector<float> wrong = right;
  wrong[1] += 0.01f;
  CHECK(!check_gradient(wrong, f, x, 1e-3, 10, 1e-4, 1e-6, "f").ok);
}

TEST_CASE("relu backward matches finite differences of the host reference", "[core][grad]") {
  Device& d = test_device();
  HostRng rng(5);
  const size_t n = 300;
  std::vector<float> x = rng.uniform_vector(n), dy = rng.uniform_vector(n);
  Tensor tx = Tensor::from_host(d, {n}, x), tdy = Tensor::from_host(d, {n}, dy);
  Tensor dx = Tensor::empty(d, {n});
  relu_backward(tx, tdy, 0.0f, dx);
  std::vector<double> xd(x.begin(), x.end());
  auto loss = [&](const std::vector<double>& v) {
    double s = 0;
    for (size_t i = 0; i < n; ++i) s += (v[i] > 0 ? v[i] : 0) * dy[i];
    return s;
  };
  // Points within 2*eps of the kink at 0 are not differentiable there: skip them.
  auto near_kink = [&](size_t i) { return std::fabs(x[i]) < 1e-2; };
  CloseReport r = check_gradient(dx.to_host(), loss, xd, 1e-3, 100, 1e-4, 1e-6, "relu dx", near_kink);
  INFO(r.message);
  CHECK(r.ok);
}

TEST_CASE("config errors name file, line and key", "[core][config]") {
  ConfigNode root = ConfigNode::load_string("data:\n  skip_frames: two\n  trg: skels\n", "exp.yaml");
  ConfigNode data = root.section("data");
  try {
    data.get_size("skip_frames", 1);
    FAIL("expected ConfigError");
  } catch (const ConfigError& e) {
    std::string m = e.what();
    CHECK(m.find("exp.yaml:2") != std::string::npos);
    CHECK(m.find("data.skip_frames") != std::string::npos);
    CHECK(m.find("an integer") != std::string::npos);
  }
  try {
    data.check_keys({"skip_frames"});
    FAIL("expected ConfigError");
  } catch (const ConfigError& e) {
    CHECK(std::string(e.what()).find("exp.yaml:3: key 'data.trg': unknown key") != std::string::npos);
  }
  CHECK_THROWS_AS(root.section("model"), ConfigError);
  CHECK_THROWS_AS(ConfigNode::load_string("a: [1, 2\n", "bad.yaml"), ConfigError);
}

TEST_CASE("configs refuse duplicate keys, non-scalar keys, deep nesting and non-finite numbers",
          "[core][config]") {
  CHECK_THROWS_WITH(ConfigNode::load_string("model:\n  hidden_size: 64\n  hidden_size: 128\n", "dup.yaml"),
                    Catch::Contains("dup.yaml:3") && Catch::Contains("'model.hidden_size' is given twice") &&
                        Catch::Contains("first at line 2"));
  CHECK_THROWS_WITH(ConfigNode::load_string("data:\n  ? [a, b]\n  : 1\n", "key.yaml"),
                    Catch::Contains("key.yaml:2") && Catch::Contains("plain name"));
  std::string deep = "a: ";
  for (int i = 0; i < 40; ++i) deep += "[";
  for (int i = 0; i < 40; ++i) deep += "]";
  CHECK_THROWS_WITH(ConfigNode::load_string(deep + "\n", "deep.yaml"),
                    Catch::Contains("deep.yaml") && Catch::Contains("nesting deeper"));
  ConfigNode root = ConfigNode::load_string("t:\n  rate: .nan\n  weight: .inf\n  ok: 0.5\n", "nan.yaml");
  ConfigNode t = root.section("t");
  CHECK_THROWS_WITH(t.get_probability("rate", 0.0),
                    Catch::Contains("nan.yaml:2") && Catch::Contains("finite"));
  CHECK_THROWS_WITH(t.get_weight("weight", 0.0), Catch::Contains("nan.yaml:3") && Catch::Contains("finite"));
  CHECK(t.get_probability("ok", 0.0) == 0.5);
  // The same checks on a --set value.
  CHECK_THROWS_WITH(root.apply_override("t.m={a: 1, a: 2}"), Catch::Contains("given twice"));
}

TEST_CASE("config overrides (--set) parse YAML values and create keys", "[core][config]") {
  ConfigNode root = ConfigNode::load_string("training:\n  lr: 0.001\n", "exp.yaml");
  root.apply_override("training.lr=0.0005");
  root.apply_override("training.stage=bcd");
  root.apply_override("model.heads=4");
  CHECK(root.section("training").get_positive("lr", 1) == Approx(0.0005));
  CHECK(root.section("training").get<std::string>("stage", "") == "bcd");
  CHECK(root.section("model").get_size("heads", 1) == 4);
  try {
    root.section("model").check_keys({"layers"});
    FAIL("expected ConfigError");
  } catch (const ConfigError& e) {
    CHECK(std::string(e.what()).find("--set") != std::string::npos);
  }
  CHECK_THROWS_AS(root.apply_override("novalue"), ConfigError);
}
