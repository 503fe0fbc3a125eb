// Per-device GEMM tuning: ranges, the shipped table, the tuning file (docs/tuning.md).
#include "core/gemm_tuning.hpp"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/atomic_output.hpp"
#include "core/device.hpp"
#include "core/error.hpp"

namespace momp {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kFormat = 1;  // "momp_tuning": the file format's version

// Field name, member and allowed range, in file order: the one list the reader, the writer
// and validate() share.
struct Field {
  const char* name;
  int GemmTuning::*member;
  std::vector<int> allowed;  // the allowed values; empty: [lo, hi]
  int lo, hi;
};
const std::vector<Field>& fields() {
  static const std::vector<Field> f = {{"mr", &GemmTuning::mr, {}, 1, 16},
                                       {"nv", &GemmTuning::nv, {}, 1, 4},
                                       {"mr_kblocked", &GemmTuning::mr_kblocked, {}, 1, 16},
                                       {"nv_kblocked", &GemmTuning::nv_kblocked, {}, 1, 4},
                                       {"ku", &GemmTuning::ku, {1, 2, 4, 8, 16}, 0, 0},
                                       {"kc", &GemmTuning::kc, {}, 0, 8192},
                                       {"kc_from_k", &GemmTuning::kc_from_k, {}, 1, 1 << 30},
                                       {"local_cols", &GemmTuning::local_cols, {1, 2, 4, 8, 16}, 0, 0},
                                       {"local_rows", &GemmTuning::local_rows, {1, 2, 4, 8, 16, 32}, 0, 0},
                                       {"pack", &GemmTuning::pack, {0, 1}, 0, 0}};
  return f;
}

std::string range_text(const Field& f) {
  if (f.allowed.empty()) return std::to_string(f.lo) + ".." + std::to_string(f.hi);
  std::string s = "one of";
  for (int v : f.allowed) s += " " + std::to_string(v);
  return s;
}

bool in_range(const Field& f, long long v) {
  if (f.allowed.empty()) return v >= f.lo && v <= f.hi;
  for (int a : f.allowed)
    if (v == a) return true;
  return false;
}

// The shipped entries, first match wins. Globs match tuning_key(): PoCL's device version ends in
// its compile target ("HSTR: pthread-x86_64-pc-linux-gnu-skylake-avx512"; "cpu-..." in newer
// PoCL), so the target's name is the last part of the key.
struct Shipped {
  std::vector<const char*> globs;
  GemmTuning gemm;
};
const std::vector<Shipped>& shipped() {
  // AVX-512 (32 zmm): 8 x 32 blocks keep 16 float16 accumulators and 2 B vectors in registers;
  // the k-blocked variant's 8 x 48 (24 accumulators) loads a third less of A per FMA.
  // Measured on skylake-avx512 (docs/benchmarks.md, GEMM against OpenBLAS); the other AVX-512
  // targets have the same register file but are not measured yet.
  const GemmTuning avx512{8, 2, 8, 3, 8, 256, 1024, 8, 8};
  // AVX2 (16 ymm, a float16 is two): 6 x 16 blocks keep 12 accumulator registers, 2 for B and a
  // broadcast of A. `momp tune` on an AMD EPYC Zen 3 (PoCL pthread-haswell, 2 cores) kept that
  // block and chose KU4 and 4 row blocks a work-group: 1.156x the earlier guess (KU8 WG8x8)
  // over the model's GEMM mix (docs/tuning.md, The shipped entries).
  // Packing the k-blocked products' panels (PACK_A, PACK_B) made a training step's weight
  // gradients 1.3-1.5x faster there (docs/benchmarks.md, The weight gradients: packed
  // k-panels); AVX-512 is not measured with it yet.
  const GemmTuning avx2{6, 1, 6, 1, 4, 256, 1024, 8, 4, 1};
  static const std::vector<Shipped> table = {
      {{"* | * | *HSTR: *-skylake-avx512"}, avx512},
      {{"* | * | *HSTR: *-cascadelake", "* | * | *HSTR: *-cooperlake", "* | * | *HSTR: *-icelake-server",
        "* | * | *HSTR: *-icelake-client", "* | * | *HSTR: *-tigerlake", "* | * | *HSTR: *-rocketlake",
        "* | * | *HSTR: *-sapphirerapids", "* | * | *HSTR: *-znver4"},
       avx512},
      {{"* | * | *HSTR: *-haswell", "* | * | *HSTR: *-core-avx2", "* | * | *HSTR: *-broadwell",
        "* | * | *HSTR: *-skylake", "* | * | *HSTR: *-alderlake", "* | * | *HSTR: *-raptorlake",
        "* | * | *HSTR: *-znver1", "* | * | *HSTR: *-znver2", "* | * | *HSTR: *-znver3",
        "* | * | *HSTR: *-x86-64-v3", "*zen*"},
       avx2},
  };
  return table;
}

[[noreturn]] void bad(const std::string& path, const std::string& what) {
  throw ConfigError("tuning file " + path + ": " + what);
}

std::string entry_name(const std::string& key) { return "devices[\"" + key + "\"]"; }

// The GEMM fields of one entry, every one present, an integer and in range.
GemmTuning parse_gemm(const json& j, const std::string& path, const std::string& where) {
  if (!j.is_object()) bad(path, where + ": must be an object of the GEMM parameters");
  for (const auto& [name, value] : j.items()) {
    bool known = false;
    for (const Field& f : fields()) known = known || name == f.name;
    if (!known) bad(path, where + "." + name + ": unknown key");
    (void)value;
  }
  GemmTuning t;
  for (const Field& f : fields()) {
    auto it = j.find(f.name);
    if (it == j.end()) bad(path, where + "." + f.name + ": missing");
    if (!it->is_number_integer()) bad(path, where + "." + f.name + ": " + it->dump() + " is not an integer");
    const long long v = it->get<long long>();
    if (!in_range(f, v))
      bad(path, where + "." + f.name + ": " + std::to_string(v) + " is out of range (" + range_text(f) + ")");
    t.*f.member = (int)v;
  }
  try {
    validate(t, where);
  } catch (const ConfigError& e) {
    bad(path, e.what());
  }
  return t;
}

}  // namespace

bool GemmTuning::operator==(const GemmTuning& o) const {
  for (const Field& f : fields())
    if (this->*f.member != o.*f.member) return false;
  return true;
}

std::string GemmTuning::str() const {
  std::ostringstream os;
  os << "gemm MR" << mr << "/" << mr_kblocked << " NV" << nv << "/" << nv_kblocked << " KU" << ku << " KC"
     << kc;
  if (kc > 0) os << "@" << kc_from_k;
  os << " WG" << local_cols << "x" << local_rows;
  if (pack) os << " PACK";
  return os.str();
}

json GemmTuning::to_json() const {
  json j = json::object();
  for (const Field& f : fields()) j[f.name] = this->*f.member;
  return j;
}

void validate(const GemmTuning& t, const std::string& where) {
  for (const Field& f : fields())
    if (!in_range(f, t.*f.member))
      throw ConfigError(where + ": " + f.name + " " + std::to_string(t.*f.member) + " is out of range (" +
                        range_text(f) + ")");
  // More accumulators than this spill on every device, and the unrolled kernel takes seconds to
  // compile.
  if (t.mr * t.nv > 32 || t.mr_kblocked * t.nv_kblocked > 32)
    throw ConfigError(where + ": mr x nv (" + std::to_string(t.mr) + " x " + std::to_string(t.nv) + ", " +
                      std::to_string(t.mr_kblocked) + " x " + std::to_string(t.nv_kblocked) +
                      " k-blocked) must be at most 32 float16 accumulators");
  if (t.kc > 0 && t.kc < 16)
    throw ConfigError(where + ": kc " + std::to_string(t.kc) + " must be 0 or >= 16");
}

std::string tuning_key(const DeviceInfo& info) {
  return info.name + " | " + info.driver + " | " + info.version;
}

bool glob_match(const std::string& pattern, const std::string& text) {
  // Iterative matcher: on a mismatch, let the last `*` swallow one more character.
  size_t p = 0, t = 0, star = std::string::npos, mark = 0;
  while (t < text.size()) {
    if (p < pattern.size() && pattern[p] == '*') {
      star = p++;
      mark = t;
    } else if (p < pattern.size() && pattern[p] == text[t]) {
      ++p;
      ++t;
    } else if (star != std::string::npos) {
      p = star + 1;
      t = ++mark;
    } else {
      return false;
    }
  }
  while (p < pattern.size() && pattern[p] == '*') ++p;
  return p == pattern.size();
}

const GemmTuning* shipped_gemm_tuning(const std::string& key) {
  for (const Shipped& s : shipped())
    for (const char* g : s.globs)
      if (glob_match(g, key)) return &s.gemm;
  return nullptr;
}

GemmTuning fallback_gemm_tuning(bool is_cpu) {
  if (is_cpu) return GemmTuning{4, 1, 4, 1, 4, 256, 1024, 8, 8};
  // A GPU or accelerator: many small work-items, and no k-blocking (its barrier is a CPU cache
  // trick). Correct everywhere; fast nowhere until `momp tune` has measured it.
  return GemmTuning{2, 1, 2, 1, 4, 0, 1024, 8, 8};
}

TuningFilePath tuning_file_path() {
  if (const char* v = std::getenv("MOMP_TUNING"); v && *v) return {v, true};
  if (const char* x = std::getenv("XDG_CONFIG_HOME"); x && *x)
    return {(fs::path(x) / "momp" / "tuning.json").string(), false};
  if (const char* h = std::getenv("HOME"); h && *h)
    return {(fs::path(h) / ".config" / "momp" / "tuning.json").string(), false};
  return {"", false};
}

json read_tuning_file(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) bad(path, "no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in) bad(path, "cannot be read");
  std::ostringstream text;
  text << in.rdbuf();
  json j;
  try {
    j = json::parse(text.str());
  } catch (const json::exception& e) {
    bad(path, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) bad(path, "must be a JSON object {\"momp_tuning\": 1, \"devices\": {...}}");
  for (const auto& [name, value] : j.items())
    if (name != "momp_tuning" && name != "devices") bad(path, name + ": unknown key");
  if (!j.contains("momp_tuning") || j["momp_tuning"] != kFormat)
    bad(path, "momp_tuning: must be " + std::to_string(kFormat) + " (the file format's version)");
  if (!j.contains("devices") || !j["devices"].is_object())
    bad(path, "devices: must be an object keyed by device (docs/tuning.md)");
  for (const auto& [key, entry] : j["devices"].items()) {
    const std::string where = entry_name(key);
    if (!entry.is_object()) bad(path, where + ": must be an object with \"gemm\"");
    for (const auto& [name, value] : entry.items())
      if (name != "gemm" && name != "measured") bad(path, where + "." + name + ": unknown key");
    if (!entry.contains("gemm")) bad(path, where + ".gemm: missing");
    parse_gemm(entry["gemm"], path, where + ".gemm");
  }
  return j;
}

bool tuning_entry(const json& file, const std::string& key, GemmTuning* out) {
  auto it = file["devices"].find(key);
  if (it == file["devices"].end()) return false;
  *out = parse_gemm((*it)["gemm"], "", "");  // checked when the file was read
  return true;
}

DeviceTuning resolve_tuning(const DeviceInfo& info, const TuningFilePath& file) {
  const std::string key = tuning_key(info);
  std::error_code ec;
  if (!file.path.empty() && (file.explicit_path || fs::exists(file.path, ec))) {
    if (file.explicit_path && !fs::exists(file.path, ec))
      throw ConfigError("MOMP_TUNING=" + file.path + ": no such tuning file");
    GemmTuning t;
    if (tuning_entry(read_tuning_file(file.path), key, &t)) return {t, file.path};
  }
  if (const GemmTuning* s = shipped_gemm_tuning(key)) return {*s, "shipped"};
  return {fallback_gemm_tuning(info.is_cpu), "fallback"};
}

DeviceTuning resolve_tuning(const DeviceInfo& info) { return resolve_tuning(info, tuning_file_path()); }

void write_tuning_entry(const std::string& path, const std::string& key, const GemmTuning& tuning,
                        const json& measured) {
  validate(tuning, "tuning for " + key);
  std::error_code ec;
  json j = fs::exists(path, ec) ? read_tuning_file(path)
                                : json{{"momp_tuning", kFormat}, {"devices", json::object()}};
  j["devices"][key] = {{"gemm", tuning.to_json()}, {"measured", measured}};
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) fs::create_directories(parent, ec);
  write_file_atomic(path, j.dump(2) + "\n");
}

}  // namespace momp
