// `momp bench decode`: greedy decoding speed of the shipped models (experiments/eval/), the
// KV-cached step models and, with --prefix, PT's own full-prefix recomputation beside them.
#pragma once
#include <string>
#include <vector>

#include "experiments/bench/bench_util.hpp"

namespace momp {

/// The shipped models a plain `momp bench decode` times (paths from the repository root).
inline const std::vector<std::string> kDefaultDecodeConfigs = {"configs/momp_t2p.yaml",
                                                               "configs/pt_t2p.yaml"};

struct DecodeBenchOptions {
  std::vector<std::string> configs;  ///< experiment YAMLs (model: section only); empty: the defaults
  std::vector<std::string> sets;     ///< --set overrides applied to each config
  size_t batch = 8;                  ///< sentences decoded together
  size_t frames = 120;               ///< decoder steps per sentence
  size_t src_tokens = 20;            ///< source length (random ids, the last one </s>)
  size_t src_vocab = 2892, gloss_vocab = 1089;  ///< PHOENIX14T train's sizes
  std::string timing = "gt";
  bool prefix = false;  ///< also time the full-prefix reference (O(frames^2) decoder work)
  RunTiming run;        ///< as given; the bench resolves --quick
  std::string json_path;
  bool profile = false;  ///< after the timed runs, one decode with per-launch device times
  /// A python with torch (a venv with the PyPI wheel): runs tests/peers/momp_torch.py
  /// bench-decode on the same config, shape and steps, with PoCL's thread count, and prints
  /// its line after each row with `vs torch R`.
  std::string torch_python;
};

/// Prints one line per (config, step model): ms per decode and per step, frames/s, the
/// real-time factor at 25 fps, and the loop's launches (per step and per decoded frame), host
/// syncs and buffer allocations; with torch_python the peer's line for the same step model
/// after each and `vs torch R` (R = momp's frames/s over the peer's). Returns the exit status.
int run_decode_bench(const DecodeBenchOptions& options, const DeviceOpener& open_device);

}  // namespace momp
