// Per-device GEMM tuning (docs/tuning.md): the -D parameters of kernels/gemm.cl and the host's
// launch choices in core/gemm.cpp, looked up once when a Device is opened:
//   1. the tuning file ($MOMP_TUNING, else $XDG_CONFIG_HOME/momp/tuning.json, else
//      ~/.config/momp/tuning.json), an entry keyed by tuning_key() (written by `momp tune`);
//   2. the shipped entries compiled in below, matched by glob against the same key;
//   3. a fallback that never spills (a CPU) or at least runs (any other device type).
// A malformed file is a ConfigError naming the file and the key, never a silent fallback.
#pragma once
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace momp {

struct DeviceInfo;

/// kernels/gemm.cl's block shape and the host's choices. Two variants: the plain one and the
/// k-blocked one (op(A) = A^T with a long reduction: the weight gradients), each with its own
/// register block. Ranges (validate): mr 1..16, nv 1..4, mr * nv <= 32 (float16 accumulators),
/// ku in {1, 2, 4, 8, 16}, kc 0 (never k-block) or 16..8192, kc_from_k 1..2^30, local_cols in
/// {1, 2, 4, 8, 16}, local_rows in {1, 2, 4, 8, 16, 32}, pack 0 or 1.
struct GemmTuning {
  int mr = 8, nv = 2;                    ///< plain variant: MR rows x 16*NV columns per work-item
  int mr_kblocked = 8, nv_kblocked = 3;  ///< the k-blocked variant's block
  int ku = 8;                            ///< k-loop unroll
  int kc = 256;                          ///< k-block length; 0: never k-block
  int kc_from_k = 1024;                  ///< k-block op(A) = A^T GEMMs with K >= this
  int local_cols = 8;                    ///< work-group: at most this many column blocks
  int local_rows = 8;  ///< plain variant: row blocks per work-group (halved for parallelism)
  /// k-blocked variant: 1 copies op(A) and B into contiguous k-panels first (one pack_panels
  /// launch; kernels/gemm.cl PACK_A and PACK_B), 0 reads them in place
  int pack = 0;

  bool operator==(const GemmTuning& o) const;
  bool operator!=(const GemmTuning& o) const { return !(*this == o); }
  /// "gemm MR8/8 NV2/3 KU8 KC256@1024 WG8x8": plain/k-blocked block, unroll, k-block and its
  /// threshold (KC0 when off), work-group caps; " PACK" after it when pack is on.
  std::string str() const;
  nlohmann::json to_json() const;
};

/// The tuning a device runs with and where it came from: a file path, "shipped" or "fallback".
struct DeviceTuning {
  GemmTuning gemm;
  std::string source;
};

/// Throws ConfigError "<where>: <field> <value> is out of range ..." for a value outside the
/// ranges above.
void validate(const GemmTuning& t, const std::string& where);

/// The key of a device's entries: "<CL_DEVICE_NAME> | <CL_DRIVER_VERSION> | <CL_DEVICE_VERSION>".
/// The device version matters for PoCL: it ends in the compile target (HSTR: ...-skylake-avx512),
/// which POCL_KERNELLIB_NAME can change without changing the name.
std::string tuning_key(const DeviceInfo& info);

/// The compiled-in entry whose glob matches the key (first match), or nullptr.
const GemmTuning* shipped_gemm_tuning(const std::string& key);
/// MR4 NV1 blocks for a CPU (16 accumulator registers even on AVX2); for other device types
/// small blocks without k-blocking (no barrier), so the kernel at least runs.
GemmTuning fallback_gemm_tuning(bool is_cpu);

/// `*` matches any run of characters; everything else matches itself.
bool glob_match(const std::string& pattern, const std::string& text);

/// The tuning file to read and whether it was named explicitly ($MOMP_TUNING): an explicit file
/// must exist, the default one may be missing. `path` is empty when no home is known.
struct TuningFilePath {
  std::string path;
  bool explicit_path = false;
};
TuningFilePath tuning_file_path();

/// A tuning file: {"momp_tuning": 1, "devices": {"<key>": {"gemm": {...}, "measured": {...}}}}.
/// read_tuning_file checks all of it (every field present, known and in range; "measured" is
/// free-form) and throws ConfigError naming the file and the key. A missing file is an error.
nlohmann::json read_tuning_file(const std::string& path);
/// The GEMM tuning of the entry for `key` in a file read by read_tuning_file, if there is one.
bool tuning_entry(const nlohmann::json& file, const std::string& key, GemmTuning* out);

/// Lookup for a device: the file (when `file.path` exists, or always when explicit), then the
/// shipped entries, then the fallback.
DeviceTuning resolve_tuning(const DeviceInfo& info, const TuningFilePath& file);
/// resolve_tuning with tuning_file_path().
DeviceTuning resolve_tuning(const DeviceInfo& info);

/// Writes `path` with the entry for `key` set to `tuning` (and `measured`), keeping every other
/// entry of an existing file (which must itself be valid). Atomic (write_file_atomic).
void write_tuning_entry(const std::string& path, const std::string& key, const GemmTuning& tuning,
                        const nlohmann::json& measured);

}  // namespace momp
