// `momp tune`: a search over the GEMM's tuning parameters (core/gemm_tuning.hpp) on the model's
// GEMM shape mix, the bench-scope cases of the `gemm` and `gemm_batched` op-case families (the
// shapes `momp bench kernels --filter gemm` times), and the entry it writes for this device
// (docs/tuning.md).
#pragma once
#include <cstdio>
#include <string>
#include <vector>

#include "core/gemm_tuning.hpp"
#include "experiments/bench/bench_util.hpp"

namespace momp {

class Device;

struct GemmTuneOptions {
  std::string out;      ///< the tuning file to write (empty: tuning_file_path())
  bool quick = false;   ///< 9 shapes, 3 + 2 candidates, 2 timed runs each (tests, CI)
  double seconds = -1;  ///< timed seconds per candidate over its shapes; < 0: 2 (quick: 0)
};

/// One measured candidate: time-weighted over the stage's shapes (sum of per-shape medians).
struct GemmTuneRow {
  std::string stage;  ///< "plain" (op(A) = A, forward and input-gradient shapes) or "wgrad"
  GemmTuning tuning;
  double total_ms = 0, gflops = 0;
  double vs_default = 0;  ///< the default's total over this candidate's (> 1: faster)
  std::string error;      ///< non-empty when a build or launch failed (then not a choice)
};

struct GemmTuneResult {
  DeviceTuning before;  ///< what the device ran with (the "default" of the ratios)
  GemmTuning best;      ///< the choice: per step the fastest, unless within 3% of the step's start
  double before_ms = 0, best_ms = 0;  ///< over the whole mix
  std::vector<GemmTuneRow> rows;
};

/// Measures the candidates on `device` (its tuning is restored afterwards), printing progress
/// to `log`. Deterministic in what it runs; the choice depends on the timings.
GemmTuneResult tune_gemm(Device& device, const GemmTuneOptions& options, std::FILE* log);

/// Runs every shape of the mix with `tuning` and checks each against its host reference;
/// Error naming the first shape that fails.
void verify_gemm_tuning(Device& device, const GemmTuning& tuning, bool quick);

/// `momp tune`: tune_gemm, the table, verify_gemm_tuning, then the entry for this device
/// written into the tuning file (merged, atomically). Returns the exit status.
int run_gemm_tune(const GemmTuneOptions& options, const DeviceOpener& open_device);

}  // namespace momp
