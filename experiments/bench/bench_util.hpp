// What every `momp bench` mode shares: the timing options, run statistics, the timing loop,
// and the facts a benchmark line must carry to be compared later (device, source commit, PoCL
// thread count), printed in the header and written into every JSON line.
#pragma once
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace momp {

class Device;
struct ProfileEntry;
/// How a benchmark gets the device: the CLI passes its process-wide opener (experiments/app).
using DeviceOpener = std::function<std::shared_ptr<Device>()>;

using bench_clock = std::chrono::steady_clock;

struct Stats {
  size_t runs = 0;
  double min = 0, median = 0, mean = 0, stddev = 0;
};

Stats stats_of(std::vector<double> v);

/// --min-time, --min-runs, --warmup and --quick of every mode.
struct RunTiming {
  double min_time = 0.5;
  int min_runs = 5;
  int warmup = 2;
  bool quick = false;
  /// The values a run uses: --quick's (0.1 s, 3 runs, 1 warm-up) when it is set.
  RunTiming resolved() const;
};

/// Where and what a benchmark runs: read once at its start.
struct BenchContext {
  std::string commit;       ///< source_commit()
  int threads = 0;          ///< pocl_threads()
  std::string threads_how;  ///< how pocl_threads() found it
};
BenchContext bench_context();

/// The header lines every mode prints first: device, threads, commit.
void print_bench_header(const Device& device, const BenchContext& context);

/// The JSON fields every benchmark line has: device, driver, commit, threads, warmup, runs,
/// first_call_ms and the run statistics (min_ms, median_ms, mean_ms, stddev_ms).
nlohmann::json bench_json(const Device& device, const BenchContext& context, const RunTiming& timing,
                          const Stats& stats, double first_call_ms);

/// The --profile table: the `top` kernels by device time per `per` (a step) over `runs`
/// profiled ones, each with its share of the device time and launches per step, then the rest
/// summed; first the device's busy time beside the profiled run's wall time `wall_ms` per step
/// (the difference is host time between launches).
void print_profile(const std::vector<ProfileEntry>& entries, double runs, const char* per, double wall_ms,
                   size_t top = 25);

/// The --json file, or a closed stream when `path` is empty; ConfigError if it cannot be written.
std::ofstream open_json_lines(const std::string& path);

double ms_since(bench_clock::time_point t0);

/// PoCL's worker-thread count: POCL_MAX_PTHREAD_COUNT when set, else one per compute unit;
/// `how` says which.
int pocl_threads(std::string* how);

/// Runs `once` (returning its ms) until both the minimum time and the minimum count are
/// reached; returns ms per run.
template <class F>
std::vector<double> timed_runs(F once, double min_time_s, int min_runs) {
  std::vector<double> ms;
  const auto start = bench_clock::now();
  while ((int)ms.size() < min_runs || ms_since(start) < 1000.0 * min_time_s) {
    ms.push_back(once());
    if (ms.size() >= 100000) break;
  }
  return ms;
}

/// Runs the PyTorch peer: `python tests/peers/momp_torch.py <args>` (args already quoted as
/// the shell needs), stdout and stderr together, and returns its last output line, a JSON
/// object. An Error naming `what`, the command and its whole output when it exits non-zero or
/// prints no JSON.
nlohmann::json run_torch_peer(const std::string& what, const std::string& python, const std::string& args);

/// B sentences of S random source ids for a vocabulary of src_vocab (no specials but a final
/// </s>), row-major, drawn from `seed`: the source side of the decode and train benchmarks.
/// ConfigError naming `what` when src_vocab leaves no room for a word.
std::vector<int32_t> random_source_ids(uint64_t seed, size_t B, size_t S, size_t src_vocab,
                                       const std::string& what);

}  // namespace momp
