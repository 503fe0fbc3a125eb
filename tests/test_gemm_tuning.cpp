// Per-device GEMM tuning (core/gemm_tuning.hpp, docs/tuning.md): the kernel under every allowed
// register block and every variant, the tuning file reader, the lookup order, and `momp tune`
// end to end.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>

#include <nlohmann/json.hpp>

#include "core/gemm.hpp"
#include "core/gemm_tuning.hpp"
#include "experiments/bench/tune_gemm.hpp"
#include "tests/support/opcase.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"

using namespace momp;
namespace fs = std::filesystem;

namespace {

// Sets the test device's tuning for one scope.
class WithTuning {
 public:
  WithTuning(Device& d, const GemmTuning& t) : d_(d), saved_(d.info().tuning) { d.set_tuning(t, "test"); }
  ~WithTuning() { d_.set_tuning(saved_.gemm, saved_.source); }

 private:
  Device& d_;
  DeviceTuning saved_;
};

// One batched GEMM C = op(A) op(B) + beta C0 + bias[z] (gemm_batched, per-batch bias).
struct Mnk {
  size_t batch, m, n, k;
  bool ta, tb;
  bool shared_b = false;  // one 2-D B for every batch matrix
};

std::string shape_str(const Mnk& s) {
  return "batch=" + std::to_string(s.batch) + " M=" + std::to_string(s.m) + " N=" + std::to_string(s.n) +
         " K=" + std::to_string(s.k) + " ta=" + std::to_string(s.ta) + " tb=" + std::to_string(s.tb) +
         (s.shared_b ? " shared B" : "");
}

// Runs `s` on the device (C guarded against stray writes) and compares it with a double
// reference to the float32 rounding bound (K + 3 roundings of sum |terms|, as the op cases do).
// Returns the result for a bitwise comparison.
std::vector<float> run_checked(Device& d, const Mnk& s) {
  HostRng rng(s.batch * 7 + s.m * 131 + s.n * 17 + s.k + (s.ta ? 1 : 0) + (s.tb ? 2 : 0));
  const float beta = 0.5f;
  const size_t b_mats = s.shared_b ? 1 : s.batch;
  std::vector<float> a = rng.uniform_vector(s.batch * s.m * s.k), b = rng.uniform_vector(b_mats * s.k * s.n),
                     c0 = rng.uniform_vector(s.batch * s.m * s.n), bias = rng.uniform_vector(s.batch * s.n);
  Tensor ta = Tensor::from_host(d, s.ta ? Shape{s.batch, s.k, s.m} : Shape{s.batch, s.m, s.k}, a);
  const Shape b_shape = s.tb ? Shape{s.n, s.k} : Shape{s.k, s.n};
  Tensor tb = Tensor::from_host(d, s.shared_b ? b_shape : Shape{s.batch, b_shape[0], b_shape[1]}, b);
  Tensor tbias = Tensor::from_host(d, {s.batch, s.n}, bias);
  GuardedTensor c(d, {s.batch, s.m, s.n});
  c.tensor().copy_from_host(c0);
  gemm_batched(ta, tb, c, s.ta, s.tb, 1.0f, beta, tbias);
  std::vector<float> got = c.tensor().to_host();
  std::vector<double> ref(got.size());
  double atol = 1e-30;
  for (size_t z = 0; z < s.batch; ++z)
    for (size_t i = 0; i < s.m; ++i)
      for (size_t j = 0; j < s.n; ++j) {
        double sum = 0, mag = 0;
        for (size_t p = 0; p < s.k; ++p) {
          const double x = s.ta ? a[(z * s.k + p) * s.m + i] : a[(z * s.m + i) * s.k + p];
          const size_t zb = s.shared_b ? 0 : z;
          const double y = s.tb ? b[(zb * s.n + j) * s.k + p] : b[(zb * s.k + p) * s.n + j];
          sum += x * y;
          mag += std::fabs(x * y);
        }
        const size_t e = (z * s.m + i) * s.n + j;
        ref[e] = sum + beta * c0[e] + bias[z * s.n + j];
        atol = std::max(
            atol, (s.k + 3) / 16777216.0 * (mag + std::fabs(beta * c0[e]) + std::fabs(bias[z * s.n + j])));
      }
  CloseReport r = merge({require_close(got, ref, 0.0, atol, "C"), c.check_guards("C")});
  INFO(shape_str(s) << ": " << r.message);
  CHECK(r.ok);
  return got;
}

// Runs `shapes` under `t` and under the device's own tuning: each matches the reference, and
// the bits agree (every element is one fma chain in k order, whatever the block).
void check_tuning(Device& d, const GemmTuning& t, const std::vector<Mnk>& shapes) {
  INFO("tuning " << t.str());
  std::vector<std::vector<float>> own;
  for (const Mnk& s : shapes) own.push_back(run_checked(d, s));
  WithTuning scope(d, t);
  for (size_t i = 0; i < shapes.size(); ++i) {
    const std::vector<float> got = run_checked(d, shapes[i]);
    INFO(shape_str(shapes[i]));
    CHECK(std::memcmp(got.data(), own[i].data(), got.size() * sizeof(float)) == 0);
  }
}

GemmTuning block(int mr, int nv, int ku) {
  GemmTuning t;
  t.mr = t.mr_kblocked = mr;
  t.nv = t.nv_kblocked = nv;
  t.ku = ku;
  t.kc = 16;  // k-block from K = 40 on, in blocks of 16: small shapes reach the KC variant
  t.kc_from_k = 40;
  return t;
}

fs::path temp_dir(const std::string& tag) {
  fs::path p = fs::temp_directory_path() / ("momp-test-tuning-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// Sets (or, with nullopt, unsets) an environment variable for one scope.
class EnvScope {
 public:
  EnvScope(const char* name, std::optional<std::string> value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value)
      ::setenv(name, value->c_str(), 1);
    else
      ::unsetenv(name);
  }
  ~EnvScope() {
    if (old_)
      ::setenv(name_, old_->c_str(), 1);
    else
      ::unsetenv(name_);
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

DeviceInfo fake_device(const std::string& target, bool is_cpu = true) {
  DeviceInfo info;
  info.name = "pthread-" + target + "-Some CPU";
  info.driver = "3.1+test";
  info.version = "OpenCL 3.0 PoCL HSTR: pthread-x86_64-pc-linux-gnu-" + target;
  info.is_cpu = is_cpu;
  return info;
}

// Runs f and requires a ConfigError whose message holds every one of `parts`.
template <class F>
void require_config_error(F f, std::initializer_list<std::string> parts) {
  try {
    f();
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    INFO("message: " << msg);
    for (const std::string& p : parts) CHECK(msg.find(p) != std::string::npos);
    return;
  }
  FAIL("no ConfigError thrown");
}

const char* kGemmFields = R"("mr": 6, "nv": 1, "mr_kblocked": 6, "nv_kblocked": 1, "ku": 4, "kc": 128,
  "kc_from_k": 2048, "local_cols": 4, "local_rows": 8, "pack": 0)";

}  // namespace

// Every (MR, NV) the reader allows, one program each for the general edge path (M < MR and
// M > MR not a multiple, N not a multiple of 16 NV, K through the KU loop and its tail, batched,
// per-batch bias, beta), KU and the transposes cycled; the k-blocked path on half of them (both
// NV parities of every MR), the fast path and the narrow one (N < 16) once per MR. The blocks
// are numbered over all MR and split by MR into four test cases: with a cold PoCL cache the 50
// blocks' programs took longer than ctest's 300 s on 2 cores beside other work.
namespace {

int check_blocks(int mr_lo, int mr_hi) {
  Device& d = test::test_device();
  const int kus[] = {1, 2, 4, 8, 16};
  int i = 0, checked = 0;
  for (int mr = 1; mr <= 16; ++mr)
    for (int nv = 1; nv <= 4 && mr * nv <= 32; ++nv, ++i) {
      if (mr < mr_lo || mr > mr_hi) continue;
      const int ku = kus[i % 5];
      const bool ta = (mr + nv) % 2 == 1, tb = (i / 2) % 2 == 1;
      const size_t m = mr, n = 16 * nv, k = ku;
      std::vector<Mnk> shapes = {{2, 2 * m + 1, n + 5, 2 * k + 3, ta, tb}};
      if (mr > 1) shapes.push_back({1, m - 1, 2 * n + 1, k + 1, ta, !tb});
      if (ta) shapes.push_back({1, m + 2, n + 3, 53, ta, tb});           // KC 16: 3 blocks and a tail of 5
      if (nv == 1) shapes.push_back({1, 2 * m + 3, 5, k + 2, !ta, tb});  // narrow
      if (nv == 2) shapes.push_back({2, 2 * m, 2 * n, 2 * k + 1, !ta, false});  // fast path
      check_tuning(d, block(mr, nv, ku), shapes);
      ++checked;
    }
  CHECK(i == 50);
  return checked;
}

TEST_CASE("gemm tuning: every allowed MR x NV block with MR 1-4 matches the reference and the default's bits",
          "[gemm][tuning]") {
  CHECK(check_blocks(1, 4) == 16);
}

TEST_CASE("gemm tuning: every allowed MR x NV block with MR 5-8 matches the reference and the default's bits",
          "[gemm][tuning]") {
  CHECK(check_blocks(5, 8) == 16);
}

TEST_CASE(
    "gemm tuning: every allowed MR x NV block with MR 9-12 matches the reference and the default's bits",
    "[gemm][tuning]") {
  CHECK(check_blocks(9, 12) == 10);  // NV up to 3 at MR 9 and 10, up to 2 from 11
}

TEST_CASE(
    "gemm tuning: every allowed MR x NV block with MR 13-16 matches the reference and the default's bits",
    "[gemm][tuning]") {
  CHECK(check_blocks(13, 16) == 8);
}

// The shipped entries, the fallbacks, and the largest and smallest blocks and work-groups.
std::vector<GemmTuning> shipped_and_extreme_tunings() {
  std::vector<GemmTuning> tunings = {*shipped_gemm_tuning(tuning_key(fake_device("skylake-avx512"))),
                                     *shipped_gemm_tuning(tuning_key(fake_device("haswell"))),
                                     fallback_gemm_tuning(true), fallback_gemm_tuning(false)};
  GemmTuning extreme = block(16, 2, 16);
  extreme.local_cols = 16;
  extreme.local_rows = 32;
  tunings.push_back(extreme);
  GemmTuning tiny = block(1, 1, 1);
  tiny.local_cols = 1;
  tiny.local_rows = 1;
  tunings.push_back(tiny);
  return tunings;
}

// The k-blocked variant (op(A) = A^T from the tuning's threshold on): whole blocks, edges in
// both directions with op(B) = B^T, a batch of matrices with fewer rows than a block, and a
// batch sharing one B.
std::vector<Mnk> k_blocked_shapes(const GemmTuning& t) {
  const size_t mk = t.mr_kblocked, nk = 16 * t.nv_kblocked, kk = std::max(t.kc_from_k, 40);
  return {{1, 2 * mk, nk, kk + 7, true, false},
          {1, 3 * mk + 2, nk + 9, kk + 21, true, true},
          {3, 5, 2 * nk + 3, kk + 1, true, false},
          {2, mk + 3, nk + 1, kk + 5, true, false, true}};
}

}  // namespace

// The shipped entries, the fallbacks and a few extremes through every variant: fast and edge
// paths for both transposes of A and B, M < MR, narrow N, K = 0 and 1, more rows than a
// decoding step's, and the k-blocked variant at the tuning's own threshold (or the plain one
// where k-blocking is off).
TEST_CASE("gemm tuning: the shipped and fallback entries pass every variant", "[gemm][tuning]") {
  Device& d = test::test_device();
  for (const GemmTuning& t : shipped_and_extreme_tunings()) {
    const size_t mr = t.mr, nr = 16 * t.nv;
    std::vector<Mnk> shapes;
    for (int tr = 0; tr < 4; ++tr) {
      const bool ta = tr & 1, tb = tr & 2;
      shapes.push_back({2, 4 * mr, 2 * nr, 19, ta, tb});                 // fast path
      shapes.push_back({1, 3 * mr + 1, 2 * nr + 7, 33, ta, tb});         // edge
      shapes.push_back({1, std::max<size_t>(1, mr - 1), 7, 9, ta, tb});  // M < MR, narrow
    }
    shapes.push_back({1, 5, 40, 0, false, false});  // K = 0: C = beta C + bias
    shapes.push_back({1, 9, 33, 1, true, false});
    // Above a decoding step's 64 rows, where an NN product packs B into k-panels on its own
    // and op(A) = A does not walk the rows first: a batch, an edge in both directions, a shared B.
    shapes.push_back({2, 67, 2 * nr + 7, 33, false, false});
    shapes.push_back({3, 70, nr + 1, 20, false, false, true});
    shapes.push_back({1, 67, 2 * nr + 7, 33, false, true});
    for (const Mnk& s : k_blocked_shapes(t)) shapes.push_back(s);
    check_tuning(d, t, shapes);
  }
}

// Packing the k-blocked variant's operands into k-panels (pack_panels, kernels/gemm.cl PACK_A
// and PACK_B) changes where each k step reads them, never the order of the sums: each entry,
// with packing switched, gives the reference's values and the device's own bits.
TEST_CASE("gemm tuning: packed and unpacked k-panels give the same bits", "[gemm][tuning]") {
  Device& d = test::test_device();
  for (GemmTuning t : shipped_and_extreme_tunings()) {
    t.pack = !t.pack;
    check_tuning(d, t, k_blocked_shapes(t));
  }
}

TEST_CASE("gemm tuning: the shipped entries are their measured values and AVX2's fits 16 registers",
          "[gemm][tuning]") {
  const GemmTuning* avx512 = shipped_gemm_tuning(tuning_key(fake_device("skylake-avx512")));
  REQUIRE(avx512);
  CHECK(*avx512 == GemmTuning{8, 2, 8, 3, 8, 256, 1024, 8, 8});
  for (const char* target : {"haswell", "skylake", "znver3", "alderlake"}) {
    const GemmTuning* avx2 = shipped_gemm_tuning(tuning_key(fake_device(target)));
    INFO(target);
    REQUIRE(avx2);
    // Measured on a Zen 3 (docs/tuning.md). Results and tables were made with these values
    // while pack was still 0; pack 1 keeps every bit (the packed k-panels test above).
    CHECK(*avx2 == GemmTuning{6, 1, 6, 1, 4, 256, 1024, 8, 4, 1});
    // A float16 is two ymm: accumulators plus a B row stay within 16 registers.
    CHECK(2 * avx2->mr * avx2->nv + 2 * avx2->nv <= 16);
    CHECK(2 * avx2->mr_kblocked * avx2->nv_kblocked + 2 * avx2->nv_kblocked <= 16);
  }
  CHECK(shipped_gemm_tuning(tuning_key(fake_device("znver4"))) != nullptr);
  CHECK(shipped_gemm_tuning(tuning_key(fake_device("some-future-cpu"))) == nullptr);
  CHECK(fallback_gemm_tuning(true).mr * fallback_gemm_tuning(true).nv <= 4);
  CHECK(fallback_gemm_tuning(false).kc == 0);  // no barrier kernel on a GPU by default
}

TEST_CASE("gemm tuning: glob keys match whole strings", "[gemm][tuning]") {
  CHECK(glob_match("a*c", "abc"));
  CHECK(glob_match("a*c", "ac"));
  CHECK(glob_match("*-skylake", "x-y-skylake"));
  CHECK_FALSE(glob_match("*-skylake", "x-skylake-avx512"));
  CHECK(glob_match("*zen*", "AMD zen 2"));
  CHECK_FALSE(glob_match("abc", "abcd"));
  CHECK(glob_match("*", ""));
}

TEST_CASE("gemm tuning: the device line shows the tuning and its source", "[gemm][tuning]") {
  const DeviceInfo& info = test::test_device().info();
  CHECK(info.summary().find(info.tuning.gemm.str() + " (" + info.tuning.source + ")") != std::string::npos);
  CHECK(info.tuning.gemm.str().rfind("gemm MR", 0) == 0);
  GemmTuning t;
  CHECK(t.str() == "gemm MR8/8 NV2/3 KU8 KC256@1024 WG8x8");
  t.pack = 1;
  CHECK(t.str() == "gemm MR8/8 NV2/3 KU8 KC256@1024 WG8x8 PACK");
  t.pack = 0;
  t.kc = 0;
  CHECK(t.str() == "gemm MR8/8 NV2/3 KU8 KC0 WG8x8");
}

TEST_CASE("gemm tuning: a tuning file round-trips and merges entries", "[gemm][tuning]") {
  const fs::path dir = temp_dir("roundtrip");
  const std::string path = (dir / "sub" / "tuning.json").string();  // the parent is created
  GemmTuning a{6, 1, 4, 2, 4, 128, 2048, 4, 16, 1}, b{12, 2, 8, 3, 16, 0, 1024, 16, 2, 0};
  write_tuning_entry(path, "dev A | 1 | v", a, {{"note", "first"}});
  write_tuning_entry(path, "dev B | 2 | v", b, nlohmann::json::object());
  GemmTuning got;
  nlohmann::json file = read_tuning_file(path);
  REQUIRE(tuning_entry(file, "dev A | 1 | v", &got));
  CHECK(got == a);
  REQUIRE(tuning_entry(file, "dev B | 2 | v", &got));
  CHECK(got == b);
  CHECK(file["devices"]["dev A | 1 | v"]["measured"]["note"] == "first");
  CHECK_FALSE(tuning_entry(file, "dev C | 1 | v", &got));
  write_tuning_entry(path, "dev A | 1 | v", b, nlohmann::json::object());  // replaced, B kept
  file = read_tuning_file(path);
  REQUIRE(tuning_entry(file, "dev A | 1 | v", &got));
  CHECK(got == b);
  CHECK(file["devices"].size() == 2);
  fs::remove_all(dir);
}

TEST_CASE("gemm tuning: lookup is the file's entry, then shipped, then the fallback", "[gemm][tuning]") {
  const fs::path dir = temp_dir("lookup");
  const std::string path = (dir / "tuning.json").string();
  const DeviceInfo avx512 = fake_device("skylake-avx512"), unknown = fake_device("some-future-cpu"),
                   gpu = fake_device("some-gpu", false);
  write_text(path, std::string(R"({"momp_tuning": 1, "devices": {")") + tuning_key(unknown) +
                       "\": {\"gemm\": {" + kGemmFields + "}}}}");
  const TuningFilePath file{path, false};
  DeviceTuning t = resolve_tuning(unknown, file);
  CHECK(t.source == path);
  CHECK(t.gemm == GemmTuning{6, 1, 6, 1, 4, 128, 2048, 4, 8});
  CHECK(resolve_tuning(avx512, file).source == "shipped");  // no entry for it in the file
  CHECK(resolve_tuning(avx512, file).gemm == GemmTuning{});
  t = resolve_tuning(fake_device("other-cpu"), file);
  CHECK(t.source == "fallback");
  CHECK(t.gemm == fallback_gemm_tuning(true));
  CHECK(resolve_tuning(gpu, file).gemm == fallback_gemm_tuning(false));
  // A key differing only in the driver is another device.
  DeviceInfo other_driver = unknown;
  other_driver.driver = "3.2";
  CHECK(resolve_tuning(other_driver, file).source == "fallback");
  // A missing default file is skipped; a missing explicit one is an error.
  CHECK(resolve_tuning(unknown, TuningFilePath{(dir / "none.json").string(), false}).source == "fallback");
  require_config_error(
      [&] {
        resolve_tuning(unknown, TuningFilePath{(dir / "none.json").string(), true});
      },
      {"MOMP_TUNING", "none.json"});

  // Where the file is looked for.
  {
    EnvScope m("MOMP_TUNING", path), x("XDG_CONFIG_HOME", "/xdg"), h("HOME", "/home/u");
    CHECK(tuning_file_path().path == path);
    CHECK(tuning_file_path().explicit_path);
    CHECK(resolve_tuning(unknown).source == path);
  }
  {
    EnvScope m("MOMP_TUNING", std::string()), x("XDG_CONFIG_HOME", "/xdg"), h("HOME", "/home/u");
    CHECK(tuning_file_path().path == "/xdg/momp/tuning.json");
    CHECK_FALSE(tuning_file_path().explicit_path);
  }
  {
    EnvScope m("MOMP_TUNING", std::nullopt), x("XDG_CONFIG_HOME", std::nullopt), h("HOME", "/home/u");
    CHECK(tuning_file_path().path == "/home/u/.config/momp/tuning.json");
  }
  {
    EnvScope m("MOMP_TUNING", std::nullopt), x("XDG_CONFIG_HOME", dir.string()), h("HOME", "/home/u");
    fs::create_directories(dir / "momp");
    fs::copy_file(path, dir / "momp" / "tuning.json");
    CHECK(resolve_tuning(unknown).source == (dir / "momp" / "tuning.json").string());
  }
  fs::remove_all(dir);
}

TEST_CASE("gemm tuning: a malformed tuning file is an error naming the file and the key", "[gemm][tuning]") {
  const fs::path dir = temp_dir("malformed");
  const std::string path = (dir / "tuning.json").string();
  auto entry = [](const std::string& gemm) {
    return std::string(R"({"momp_tuning": 1, "devices": {"dev X | 1 | v": {"gemm": {)") + gemm + "}}}}";
  };
  auto expect = [&](const std::string& text, std::initializer_list<std::string> parts) {
    write_text(path, text);
    INFO(text);
    require_config_error([&] { read_tuning_file(path); }, parts);
  };
  const std::string ok = kGemmFields;
  expect("{not json", {path, "not valid JSON"});
  expect("[1, 2]", {path, "JSON object"});
  expect(R"({"devices": {}})", {path, "momp_tuning"});
  expect(R"({"momp_tuning": 2, "devices": {}})", {path, "momp_tuning"});
  expect(R"({"momp_tuning": 1, "devices": {}, "extra": 1})", {path, "extra: unknown key"});
  expect(R"({"momp_tuning": 1, "devices": []})", {path, "devices"});
  expect(R"({"momp_tuning": 1, "devices": {"dev X | 1 | v": {}}})", {path, "dev X | 1 | v", "gemm: missing"});
  expect(R"({"momp_tuning": 1, "devices": {"dev X | 1 | v": {"gemm": {}, "other": 1}}})",
         {path, "dev X | 1 | v", "other: unknown key"});
  std::string s = ok;
  expect(entry(s.replace(s.find("\"mr\": 6"), 7, "\"mr\": 17")),
         {path, "dev X | 1 | v", "gemm.mr", "17", "1..16"});
  s = ok;
  expect(entry(s.replace(s.find("\"nv\": 1"), 7, "\"nv\": 0")), {path, "gemm.nv", "0"});
  s = ok;
  expect(entry(s.replace(s.find("\"pack\": 0"), 9, "\"pack\": 2")), {path, "gemm.pack", "2", "one of 0 1"});
  s = ok;
  expect(entry(s.replace(s.find("\"ku\": 4"), 7, "\"ku\": 3")), {path, "gemm.ku", "3", "one of 1 2 4 8 16"});
  s = ok;
  expect(entry(s.replace(s.find("\"kc\": 128"), 9, "\"kc\": 8")), {path, "kc 8", "0 or >= 16"});
  s = ok;
  expect(entry(s.replace(s.find("\"local_rows\": 8"), 15, "\"local_rows\": 3")), {path, "gemm.local_rows"});
  s = ok;
  s.replace(s.find("\"mr\": 6"), 7, "\"mr\": 16");
  expect(entry(s.replace(s.find("\"nv\": 1"), 7, "\"nv\": 4")), {path, "at most 32"});
  s = ok;
  expect(entry(s.replace(s.find("\"mr\": 6"), 7, "\"mr\": \"6\"")), {path, "gemm.mr", "not an integer"});
  s = ok;
  expect(entry(s.replace(s.find("\"mr\": 6"), 7, "\"mr\": 6.5")), {path, "gemm.mr", "not an integer"});
  s = ok;
  expect(entry(s.replace(s.find("\"mr\": 6,"), 8, "")), {path, "gemm.mr: missing"});
  expect(entry(ok + ", \"mrr\": 1"), {path, "gemm.mrr: unknown key"});
  // Through the device lookup too: a bad file never falls back silently.
  write_text(path, entry(ok + ", \"mrr\": 1"));
  require_config_error(
      [&] {
        resolve_tuning(fake_device("skylake-avx512"), TuningFilePath{path, false});
      },
      {path, "mrr"});
  // And set_tuning checks its values.
  GemmTuning bad;
  bad.mr = 0;
  require_config_error([&] { test::test_device().set_tuning(bad, "test"); }, {"mr 0", "1..16"});
  fs::remove_all(dir);
}

TEST_CASE("gemm tuning: the quick search measures, restores the device and picks a verified tuning",
          "[gemm][tuning]") {
  Device& d = test::test_device();
  const DeviceTuning before = d.info().tuning;
  GemmTuneOptions o;
  o.quick = true;
  std::FILE* log = std::tmpfile();
  const GemmTuneResult r = tune_gemm(d, o, log);
  std::fclose(log);
  CHECK(d.info().tuning.gemm == before.gemm);
  CHECK(d.info().tuning.source == before.source);
  REQUIRE(r.rows.size() >= 4);
  for (const GemmTuneRow& row : r.rows) {
    INFO(row.stage << " " << row.tuning.str() << " " << row.error);
    CHECK(row.error.empty());
    CHECK(row.total_ms > 0);
  }
  CHECK(r.rows[0].tuning == before.gemm);
  CHECK(r.rows[0].vs_default == 1.0);
  CHECK(r.before.gemm == before.gemm);
  CHECK_NOTHROW(validate(r.best, "best"));
  CHECK_NOTHROW(verify_gemm_tuning(d, r.best, true));
}

TEST_CASE("gemm tuning: momp tune --quick writes an entry that a fresh device then uses", "[gemm][tuning]") {
  const fs::path dir = temp_dir("cli");
  const std::string out = (dir / "tuning.json").string();
  // The child's own lookup sees no user file (an empty XDG directory).
  const test::RunResult run =
      test::run_command("MOMP_TUNING= XDG_CONFIG_HOME=" + test::quoted(dir.string()) + " " +
                        test::quoted(MOMP_BINARY) + " tune --quick --out " + test::quoted(out) + " 2>&1");
  INFO(run.output);
  REQUIRE(run.status == 0);
  CHECK(run.output.find("vs default") != std::string::npos);
  CHECK(run.output.find("(default)") != std::string::npos);
  CHECK(run.output.find("chosen: gemm MR") != std::string::npos);
  CHECK(run.output.find("verified") != std::string::npos);

  const std::string key = tuning_key(test::test_device().info());
  GemmTuning written;
  REQUIRE(tuning_entry(read_tuning_file(out), key, &written));
  EnvScope env("MOMP_TUNING", out);
  std::shared_ptr<Device> fresh = Device::open();
  CHECK(fresh->info().tuning.source == out);
  CHECK(fresh->info().tuning.gemm == written);
  CHECK(fresh->info().summary().find("(" + out + ")") != std::string::npos);
  run_checked(*fresh, {2, 37, 70, 41, false, true});
  run_checked(*fresh, {1, 33, 65, 1100, true, false});
  fresh.reset();
  fs::remove_all(dir);
}
