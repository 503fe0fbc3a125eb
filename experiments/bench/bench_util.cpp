#include "experiments/bench/bench_util.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <thread>

#include "core/device.hpp"
#include "core/error.hpp"
#include "core/host_rng.hpp"
#include "core/source_dir.hpp"
#include "experiments/data/vocabulary.hpp"

namespace momp {

Stats stats_of(std::vector<double> v) {
  Stats s;
  s.runs = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.min = v.front();
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  s.mean = std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  double ss = 0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.stddev = v.size() > 1 ? std::sqrt(ss / (v.size() - 1)) : 0.0;
  return s;
}

RunTiming RunTiming::resolved() const {
  if (!quick) return *this;
  return RunTiming{0.1, 3, 1, true};
}

BenchContext bench_context() {
  BenchContext c;
  c.threads = pocl_threads(&c.threads_how);
  c.commit = source_commit();
  return c;
}

void print_bench_header(const Device& device, const BenchContext& context) {
  std::printf("device: %s\n", device.info().summary().c_str());
  std::printf("threads: %s | commit %s\n", context.threads_how.c_str(), context.commit.c_str());
}

nlohmann::json bench_json(const Device& device, const BenchContext& context, const RunTiming& timing,
                          const Stats& stats, double first_call_ms) {
  return {{"device", device.info().name},   {"driver", device.info().driver},
          {"commit", context.commit},       {"threads", context.threads},
          {"warmup", timing.warmup},        {"runs", stats.runs},
          {"first_call_ms", first_call_ms}, {"min_ms", stats.min},
          {"median_ms", stats.median},      {"mean_ms", stats.mean},
          {"stddev_ms", stats.stddev}};
}

void print_profile(const std::vector<ProfileEntry>& entries, double runs, const char* per, double wall_ms,
                   size_t top) {
  double busy = 0;
  uint64_t launches = 0;
  for (const ProfileEntry& e : entries) {
    busy += e.ms;
    launches += e.launches;
  }
  busy /= runs;
  std::printf("  profile per %s: device busy %.2f ms of %.2f ms wall (%.0f%%), %.1f launches\n", per, busy,
              wall_ms, 100.0 * busy / wall_ms, (double)launches / runs);
  std::printf("  %10s %7s %9s  %s\n", "ms", "share", "launches", "kernel");
  double rest_ms = 0;
  uint64_t rest_launches = 0;
  for (size_t i = 0; i < entries.size(); ++i) {
    const ProfileEntry& e = entries[i];
    if (i >= top) {
      rest_ms += e.ms;
      rest_launches += e.launches;
      continue;
    }
    std::printf("  %10.3f %6.1f%% %9.1f  %s\n", e.ms / runs, 100.0 * e.ms / runs / busy,
                (double)e.launches / runs, e.what.c_str());
  }
  if (entries.size() > top)
    std::printf("  %10.3f %6.1f%% %9.1f  (%zu more)\n", rest_ms / runs, 100.0 * rest_ms / runs / busy,
                (double)rest_launches / runs, entries.size() - top);
  std::fflush(stdout);
}

std::ofstream open_json_lines(const std::string& path) {
  std::ofstream json;
  if (path.empty()) return json;
  json.open(path);
  if (!json) throw ConfigError("--json: cannot write " + path);
  return json;
}

double ms_since(bench_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(bench_clock::now() - t0).count();
}

int pocl_threads(std::string* how) {
  if (const char* v = std::getenv("POCL_MAX_PTHREAD_COUNT"); v && std::atoi(v) > 0) {
    *how = std::string("POCL_MAX_PTHREAD_COUNT=") + v;
    return std::atoi(v);
  }
  *how = "POCL_MAX_PTHREAD_COUNT unset (PoCL uses one thread per core)";
  return (int)std::max(1u, std::thread::hardware_concurrency());
}

nlohmann::json run_torch_peer(const std::string& what, const std::string& python, const std::string& args) {
  const std::string cmd = python + " " + source_dir() + "/tests/peers/momp_torch.py " + args + " 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) throw Error(what + ": cannot run " + cmd);
  std::string output;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, pipe)) > 0;) output.append(buf, n);
  const int status = ::pclose(pipe);
  const size_t brace = output.rfind("\n{");
  const std::string last = output.substr(brace == std::string::npos ? 0 : brace + 1);
  if (status != 0 || last.empty() || last[0] != '{')
    throw Error(what + ": the torch peer failed (" + cmd + "):\n" + output);
  try {
    return nlohmann::json::parse(last);
  } catch (const nlohmann::json::exception& e) {
    throw Error(what + ": the torch peer printed no JSON line (" + cmd + "): " + e.what() + "\n" + output);
  }
}

std::vector<int32_t> random_source_ids(uint64_t seed, size_t B, size_t S, size_t src_vocab,
                                       const std::string& what) {
  static const Vocabulary specials = Vocabulary::build(Vocabulary::Kind::source, {});
  const size_t words = specials.size();  // the first word's id
  if (src_vocab <= words)
    throw ConfigError(what + ": --src-vocab must be > " + std::to_string(words) +
                      " (the specials and at least one word)");
  HostRng rng(seed);
  std::vector<int32_t> src(B * S);
  for (size_t i = 0; i < B * S; ++i)
    src[i] = i % S == S - 1 ? specials.eos() : (int32_t)(words + rng.next() % (src_vocab - words));
  return src;
}

}  // namespace momp
