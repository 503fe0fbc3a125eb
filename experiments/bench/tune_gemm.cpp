// `momp tune` (docs/tuning.md): a staged search over the GEMM tuning on the model's shape mix.
//   plain  (forward and input-gradient shapes, op(A) = A): the register block MR x NV, then the
//          k unroll KU, then the work-group caps, each step starting from the best so far;
//   wgrad  (the weight gradients, op(A) = A^T, K = B*T rows): the k-blocked variant's block, no
//          k-blocking at all, then the k-block length.
// Every step measures its candidates and the device's current tuning (the default of the
// ratios) interleaved shape by shape, so the load of a shared machine falls on all alike; a
// step keeps its starting point unless its best is 3% faster (less is noise here).
#include "experiments/bench/tune_gemm.hpp"

#include <algorithm>
#include <ctime>
#include <memory>

#include <nlohmann/json.hpp>

#include "core/device.hpp"
#include "core/error.hpp"
#include "tests/support/opcase.hpp"

namespace momp {
namespace {

constexpr double kMargin = 1.03;  // a step keeps its base unless beaten by 3%

// Register blocks to try: 16-register (AVX2: a float16 is two ymm) and 32-register (AVX-512)
// shapes, and small ones for GPUs.
const std::vector<std::pair<int, int>> kBlocks = {{2, 1},  {4, 1}, {6, 1}, {8, 1}, {12, 1},
                                                  {16, 1}, {4, 2}, {6, 2}, {8, 2}, {12, 2},
                                                  {4, 3},  {6, 3}, {8, 3}, {4, 4}, {6, 4}};

struct MixCase {
  std::string name;
  std::unique_ptr<OpCase> c;
  bool wgrad;  // op(A) = A^T: the k-blocked variant's shapes
};

// The bench-scope cases of the GEMM families, fresh (setup() allocates; destroying a case frees
// its buffers). Quick: every 10th `gemm` case, which takes NT, NN and TN shapes in turn.
std::vector<MixCase> model_mix(bool quick) {
  std::vector<MixCase> mix;
  for (const std::string family : {"gemm", "gemm_batched"}) {
    auto cases = Registry<OpCaseFamily>::instance().get(family, "op case family").make(CaseScope::bench);
    for (size_t i = 0; i < cases.size(); ++i) {
      if (quick && (family != "gemm" || i % 10 != 0)) continue;
      const std::string params = cases[i]->params();
      mix.push_back(
          {family + "(" + params + ")", std::move(cases[i]), params.find("ta=1") != std::string::npos});
    }
  }
  return mix;
}

// Restores a device's tuning when a search or check ends, also by an exception.
class TuningGuard {
 public:
  explicit TuningGuard(Device& d) : d_(d), saved_(d.info().tuning) {}
  ~TuningGuard() {
    try {
      d_.set_tuning(saved_.gemm, saved_.source);
    } catch (...) {
    }
  }

 private:
  Device& d_;
  DeviceTuning saved_;
};

struct Timing {
  double seconds;  // timed seconds per candidate over the step's shapes
  int warmup, min_runs;
};

// Times `candidates` (the first is the default) on the mix's shapes of `stage`, interleaved
// shape by shape with the order reversed on every other shape.
std::vector<GemmTuneRow> measure(Device& d, const std::string& stage,
                                 const std::vector<GemmTuning>& candidates, bool quick, const Timing& tm,
                                 std::FILE* log) {
  std::vector<GemmTuneRow> rows(candidates.size());
  std::vector<double> flops(candidates.size(), 0.0);
  for (size_t i = 0; i < rows.size(); ++i) {
    rows[i].stage = stage;
    rows[i].tuning = candidates[i];
  }
  std::vector<MixCase> mix = model_mix(quick);
  mix.erase(
      std::remove_if(mix.begin(), mix.end(), [&](const MixCase& m) { return m.wgrad != (stage == "wgrad"); }),
      mix.end());
  std::fprintf(log, "%s: %zu candidates x %zu shapes\n", stage.c_str(), candidates.size(), mix.size());
  std::fflush(log);
  const double min_time = tm.seconds / std::max<size_t>(1, mix.size());
  for (size_t s = 0; s < mix.size(); ++s) {
    OpCase& c = *mix[s].c;
    c.setup(d);
    for (size_t j = 0; j < rows.size(); ++j) {
      GemmTuneRow& row = rows[s % 2 ? rows.size() - 1 - j : j];
      if (!row.error.empty()) continue;
      try {
        d.set_tuning(row.tuning, "candidate");
        c.run();  // the first call builds the kernels: untimed
        d.finish();
        for (int w = 0; w < tm.warmup; ++w) c.run();
        d.finish();
        const Stats st = stats_of(timed_runs(
            [&] {
              auto t0 = bench_clock::now();
              c.run();
              d.finish();
              return ms_since(t0);
            },
            min_time, tm.min_runs));
        row.total_ms += st.median;
        flops[&row - rows.data()] += c.flops();
      } catch (const Error& e) {
        row.error = e.what();
      }
    }
    mix[s].c.reset();  // frees the shape's buffers
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    if (!rows[i].error.empty()) continue;
    rows[i].gflops = flops[i] / (rows[i].total_ms * 1e6);
    if (rows[0].error.empty()) rows[i].vs_default = rows[0].total_ms / rows[i].total_ms;
  }
  return rows;
}

// The fastest row that ran, unless it beats `base` (the step's starting point) by less than the
// margin. The default (row 0) is there for the ratios and is a choice only as the base.
GemmTuning pick(const std::vector<GemmTuneRow>& rows, const GemmTuning& base) {
  const GemmTuneRow *best = nullptr, *base_row = nullptr;
  for (size_t i = 0; i < rows.size(); ++i) {
    const GemmTuneRow& r = rows[i];
    if (!r.error.empty() || (i == 0 && r.tuning != base)) continue;
    if (r.tuning == base) base_row = &r;
    if (!best || r.total_ms < best->total_ms) best = &r;
  }
  MOMP_CHECK(best, "momp tune: every candidate failed; the first: " << rows[0].error);
  if (base_row && best->total_ms * kMargin > base_row->total_ms) return base;
  return best->tuning;
}

void add_unique(std::vector<GemmTuning>& list, const GemmTuning& t) {
  if (std::find(list.begin(), list.end(), t) == list.end()) list.push_back(t);
}

// One step: the default first, then `base` and its variations by `vary`; returns the pick.
template <class Vary>
GemmTuning step(Device& d, GemmTuneResult& result, const std::string& stage, const GemmTuning& base,
                const std::vector<GemmTuning>& extra, bool quick, const Timing& tm, std::FILE* log,
                Vary vary) {
  std::vector<GemmTuning> list = {result.before.gemm};
  add_unique(list, base);
  for (const GemmTuning& e : extra) add_unique(list, e);
  vary(list, base);
  std::vector<GemmTuneRow> rows = measure(d, stage, list, quick, tm, log);
  const GemmTuning chosen = pick(rows, base);
  result.rows.insert(result.rows.end(), rows.begin(), rows.end());
  return chosen;
}

double row_ms(const GemmTuneResult& r, const std::string& stage, const GemmTuning& t) {
  // The last measurement of `t` in `stage` (each step re-measures the default and the base).
  for (auto it = r.rows.rbegin(); it != r.rows.rend(); ++it)
    if (it->stage == stage && it->tuning == t && it->error.empty()) return it->total_ms;
  return 0;
}

void print_rows(const GemmTuneResult& r, std::FILE* out) {
  std::fprintf(out, "\n%-6s  %-40s  %10s  %7s  %10s\n", "stage", "candidate", "ms (sum)", "GFLOPS",
               "vs default");
  for (const GemmTuneRow& row : r.rows) {
    const bool is_default = row.tuning == r.before.gemm;
    if (!row.error.empty()) {
      std::fprintf(out, "%-6s  %-40s  FAILED: %s\n", row.stage.c_str(), row.tuning.str().c_str(),
                   row.error.c_str());
      continue;
    }
    std::fprintf(out, "%-6s  %-40s  %10.1f  %7.0f  %10.3f%s\n", row.stage.c_str(), row.tuning.str().c_str(),
                 row.total_ms, row.gflops, row.vs_default, is_default ? "  (default)" : "");
  }
}

}  // namespace

GemmTuneResult tune_gemm(Device& d, const GemmTuneOptions& o, std::FILE* log) {
  TuningGuard guard(d);
  GemmTuneResult r;
  r.before = d.info().tuning;
  const Timing tm{o.seconds >= 0 ? o.seconds : (o.quick ? 0.0 : 2.0), 1, o.quick ? 2 : 3};
  // The compiled-in choice for this device (shipped or fallback), in case a file entry is worse.
  const GemmTuning builtin = resolve_tuning(d.info(), TuningFilePath{}).gemm;

  // plain: the register block, then KU, then the work-group caps.
  GemmTuning plain = step(d, r, "plain", r.before.gemm, {builtin}, o.quick, tm, log,
                          [&](std::vector<GemmTuning>& list, const GemmTuning& base) {
                            for (auto [mr, nv] : kBlocks) {
                              if (o.quick && !(mr == 4 && nv == 1)) continue;
                              GemmTuning t = base;
                              t.mr = mr;
                              t.nv = nv;
                              add_unique(list, t);
                            }
                          });
  if (!o.quick) {
    plain = step(d, r, "plain", plain, {}, false, tm, log,
                 [](std::vector<GemmTuning>& list, const GemmTuning& base) {
                   for (int ku : {2, 4, 8, 16}) {
                     GemmTuning t = base;
                     t.ku = ku;
                     add_unique(list, t);
                   }
                 });
    plain = step(
        d, r, "plain", plain, {}, false, tm, log, [](std::vector<GemmTuning>& list, const GemmTuning& base) {
          for (auto [cols, rows] : std::vector<std::pair<int, int>>{{4, 8}, {16, 8}, {8, 4}, {8, 16}}) {
            GemmTuning t = base;
            t.local_cols = cols;
            t.local_rows = rows;
            add_unique(list, t);
          }
        });
  }

  // wgrad: with the plain variant's choice, the k-blocked block, no k-blocking, then KC.
  GemmTuning wgrad_base = plain;
  wgrad_base.mr_kblocked = r.before.gemm.mr_kblocked;
  wgrad_base.nv_kblocked = r.before.gemm.nv_kblocked;
  wgrad_base.kc = r.before.gemm.kc > 0 ? r.before.gemm.kc : 256;
  wgrad_base.kc_from_k = r.before.gemm.kc_from_k;
  wgrad_base.pack = r.before.gemm.pack;
  GemmTuning wgrad = step(d, r, "wgrad", wgrad_base, {}, o.quick, tm, log,
                          [&](std::vector<GemmTuning>& list, const GemmTuning& base) {
                            GemmTuning none = base;
                            none.kc = 0;
                            none.pack = 0;
                            add_unique(list, none);
                            GemmTuning packed = base;
                            packed.pack = !base.pack;
                            add_unique(list, packed);
                            for (auto [mr, nv] : kBlocks) {
                              if (o.quick) break;
                              GemmTuning t = base;
                              t.mr_kblocked = mr;
                              t.nv_kblocked = nv;
                              add_unique(list, t);
                            }
                          });
  if (!o.quick && wgrad.kc > 0)
    wgrad = step(d, r, "wgrad", wgrad, {}, false, tm, log,
                 [](std::vector<GemmTuning>& list, const GemmTuning& base) {
                   for (int kc : {128, 256, 512}) {
                     GemmTuning t = base;
                     t.kc = kc;
                     add_unique(list, t);
                   }
                 });

  r.best = wgrad;  // the wgrad candidates all carry the plain choice
  r.before_ms = row_ms(r, "plain", r.before.gemm) + row_ms(r, "wgrad", r.before.gemm);
  r.best_ms = row_ms(r, "plain", plain) + row_ms(r, "wgrad", wgrad);
  return r;
}

void verify_gemm_tuning(Device& d, const GemmTuning& tuning, bool quick) {
  TuningGuard guard(d);
  d.set_tuning(tuning, "verify");
  for (MixCase& m : model_mix(quick)) {
    m.c->setup(d);
    m.c->run();
    const CloseReport report = m.c->check();
    if (!report.ok)
      throw Error("momp tune: " + tuning.str() + " gives wrong results on " + m.name + ": " + report.message);
    m.c.reset();
  }
}

int run_gemm_tune(const GemmTuneOptions& o, const DeviceOpener& open_device) {
  const std::string path = o.out.empty() ? tuning_file_path().path : o.out;
  if (path.empty())
    throw ConfigError("momp tune: no --out and no HOME or XDG_CONFIG_HOME for the default file");
  const BenchContext context = bench_context();
  std::shared_ptr<Device> device = open_device();
  print_bench_header(*device, context);
  const std::string key = tuning_key(device->info());
  std::printf("key: %s\nfile: %s\n", key.c_str(), path.c_str());
  std::fflush(stdout);

  const GemmTuneResult r = tune_gemm(*device, o, stdout);
  print_rows(r, stdout);
  const double ratio = r.best_ms > 0 ? r.before_ms / r.best_ms : 0;
  std::printf("\nchosen: %s, %.3f x the default (%s, %s) over the mix (%.1f ms -> %.1f ms)\n",
              r.best.str().c_str(), ratio, r.before.gemm.str().c_str(), r.before.source.c_str(), r.before_ms,
              r.best_ms);
  std::fflush(stdout);

  verify_gemm_tuning(*device, r.best, o.quick);
  std::printf("verified: every shape of the mix matches its host reference\n");

  char when[32] = "";
  const std::time_t now = std::time(nullptr);
  std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  const nlohmann::json measured = {{"when", when},
                                   {"commit", context.commit},
                                   {"threads", context.threads},
                                   {"quick", o.quick},
                                   {"default", r.before.gemm.str() + " (" + r.before.source + ")"},
                                   {"vs_default", ratio}};
  write_tuning_entry(path, key, r.best, measured);
  std::printf("wrote %s: the entry for this device\n", path.c_str());
  return 0;
}

}  // namespace momp
