// What every `momp bench` mode shares: run statistics, the timing loop, and the facts a
// benchmark line must carry to be compared later (source commit, PoCL thread count).
#pragma once
#include <chrono>
#include <string>
#include <vector>

namespace momp {

using bench_clock = std::chrono::steady_clock;

struct Stats {
  size_t runs = 0;
  double min = 0, median = 0, mean = 0, stddev = 0;
};

Stats stats_of(std::vector<double> v);

double ms_since(bench_clock::time_point t0);

/// `git describe` of the source tree at run time (the tree is shared, so "-dirty" is likely).
std::string source_commit();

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

}  // namespace momp
