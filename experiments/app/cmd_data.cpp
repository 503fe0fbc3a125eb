// `momp data CONFIG [--compare PREFIX]`: loads and validates every split of the config's data
// section and prints corpus statistics; with --compare, checks the config's train split against
// a reference corpus by the bands of docs/data.md (exit 3 when a band is missed).
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "experiments/app/command.hpp"
#include "experiments/data/corpus_stats.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/data/vocabulary.hpp"

namespace momp {
namespace {

constexpr int kExitBandMissed = 3;

struct DataArgs {
  std::string config;
  std::string compare;
  std::vector<std::string> overrides;
};

bool exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

std::string num(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string range(float lo, float hi) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "[%.3f, %.3f]", lo, hi);
  return buf;
}

std::string files_read(const LoadReport& r) {
  std::string s;
  if (r.has_text) s += " text";
  if (r.has_gloss) s += " gloss";
  if (r.has_files) s += " files";
  s += " skels";
  if (r.has_prims) s += " prims";
  return s;
}

void print_split_line(const Split& split, const LoadReport& r) {
  std::printf("  %-6s %s: %zu sequences of %zu lines", split.name.c_str(), split.prefix.c_str(),
              split.sequences.size(), r.lines);
  if (r.skipped_empty) std::printf(", %zu without frames skipped", r.skipped_empty);
  if (r.dropped_long) std::printf(", %zu over max_sent_length dropped", r.dropped_long);
  std::printf(" (read:%s)\n", files_read(r).c_str());
}

/// Side-by-side statistics, one column per corpus.
void print_stats(const std::vector<CorpusStats>& cols, const std::vector<std::string>& headers) {
  auto row = [&](const char* name, auto cell) {
    std::printf("%-30s", name);
    for (const auto& c : cols) std::printf(" %18s", cell(c).c_str());
    std::printf("\n");
  };
  std::printf("%-30s", "statistic");
  for (const auto& h : headers) std::printf(" %18s", h.c_str());
  std::printf("\n");
  using S = const CorpusStats&;
  row("sequences", [](S s) { return std::to_string(s.sequences); });
  row("frames", [](S s) { return std::to_string(s.frames_total); });
  row("frames/seq min", [](S s) { return std::to_string(s.frames_min); });
  row("frames/seq median", [](S s) { return num("%.1f", s.frames_median); });
  row("frames/seq mean", [](S s) { return num("%.1f", s.frames_mean); });
  row("frames/seq max", [](S s) { return std::to_string(s.frames_max); });
  row("source tokens/seq mean", [](S s) { return num("%.1f", s.src_tokens_mean); });
  row("source tokens/seq max", [](S s) { return std::to_string(s.src_tokens_max); });
  row("glosses/seq mean", [](S s) { return s.has_gloss ? num("%.1f", s.gloss_tokens_mean) : "-"; });
  row("glosses/seq max", [](S s) { return s.has_gloss ? std::to_string(s.gloss_tokens_max) : "-"; });
  row("x range", [](S s) { return range(s.axis_min[0], s.axis_max[0]); });
  row("y range", [](S s) { return range(s.axis_min[1], s.axis_max[1]); });
  row("z range", [](S s) { return range(s.axis_min[2], s.axis_max[2]); });
  row("counter range", [](S s) { return range(s.counter_min, s.counter_max); });
  row("bone length deviation (raw)", [](S s) {
    double d = 0;
    for (double v : s.bone_raw_dev) d = std::max(d, v);
    return num("%.2e", d);
  });
  row("bone length deviation (scaled)", [](S s) {
    double d = 0;
    for (double v : s.bone_fit_dev) d = std::max(d, v);
    return num("%.2e", d);
  });
  row("per-frame skeleton scale spread", [](S s) { return num("%.2f%%", 100.0 * s.scale_spread); });
  row("speed/frame mean (all)", [](S s) { return num("%.5f", s.speed[kAllJoints].mean); });
  row("speed/frame p50 (all)", [](S s) { return num("%.5f", s.speed[kAllJoints].p50); });
  row("speed/frame p95 (all)", [](S s) { return num("%.5f", s.speed[kAllJoints].p95); });
  row("accel/frame mean (all)", [](S s) { return num("%.5f", s.accel[kAllJoints].mean); });
  row("accel/frame p95 (all)", [](S s) { return num("%.5f", s.accel[kAllJoints].p95); });
  row("primitive-labelled frames", [](S s) {
    return s.has_prims
               ? num("%.1f%%", 100.0 * double(s.prim_frames) / double(std::max<size_t>(s.frames_total, 1)))
               : std::string("-");
  });
}

/// Source and gloss vocabularies as training would build them (from the loaded, filtered
/// train split splits[0]), plus unknown-token rates.
void print_vocabularies(const DataConfig& cfg, const std::vector<Split>& splits) {
  RunVocabularies vocabs = load_run_vocabularies(cfg, splits[0]);
  const Vocabulary& src = vocabs.source;
  const Vocabulary& gloss = vocabs.gloss;
  std::printf(
      "vocabulary: source (%s) %zu = %zu tokens + %zu specials (%s); gloss (CTC) %zu = %zu glosses "
      "+ %zu specials (%s)\n",
      cfg.src.c_str(), src.size(), src.size() - src.specials(), src.specials(),
      cfg.src_vocab.empty() ? "built from train" : cfg.src_vocab.c_str(), gloss.size(),
      gloss.size() - gloss.specials(), gloss.specials(),
      cfg.gloss_vocab.empty() ? "built from train" : cfg.gloss_vocab.c_str());
  for (size_t i = 1; i < splits.size(); ++i) {
    size_t tokens = 0, unknown = 0, gtokens = 0, gunknown = 0;
    for (const auto& s : splits[i].sequences) {
      for (const auto& t : split_tokens(source_line(s, cfg.src))) {
        ++tokens;
        unknown += !src.contains(t);
      }
      for (const auto& t : split_tokens(s.gloss)) {
        ++gtokens;
        gunknown += !gloss.contains(t);
      }
    }
    std::printf("  %-5s unknown to train: source %zu of %zu tokens, gloss %zu of %zu\n",
                splits[i].name.c_str(), unknown, tokens, gunknown, gtokens);
  }
}

int run_compare(const DataConfig& cfg, const std::string& prefix, const std::vector<Split>& splits,
                std::vector<CorpusStats>& stats, std::vector<std::string>& headers) {
  LoadOptions opt = cfg.load_options("test");  // no length filter on the reference
  opt.require_all = false;
  LoadReport rep;
  Split ref = load_pt_split("reference", prefix, opt, &rep);
  std::printf("reference:\n");
  print_split_line(ref, rep);
  stats.push_back(compute_stats(ref, cfg.src));
  headers.push_back("reference");
  std::printf("\n");
  print_stats(stats, headers);

  std::vector<BandCheck> rows = compare_stats(stats[0], stats.back(), cfg.skip_frames);
  std::printf("\ncompare: %s (candidate: the config's train split) vs reference %s, skip_frames %d\n",
              splits[0].prefix.c_str(), prefix.c_str(), cfg.skip_frames);
  // The result sits right after the name so it stays aligned whatever the values' widths.
  std::printf("%-32s %-6s %-34s %-28s %s\n", "check", "result", "candidate", "reference", "band");
  size_t passed = 0;
  for (const auto& r : rows) {
    std::printf("%-32s %-6s %-34s %-28s %s\n", r.name.c_str(), r.pass ? "PASS" : "FAIL", r.candidate.c_str(),
                r.reference.c_str(), r.band.c_str());
    passed += r.pass;
  }
  std::printf("%zu of %zu checks passed%s\n", passed, rows.size(),
              passed == rows.size() ? "" : " (exit 3: a band was missed)");
  return passed == rows.size() ? 0 : kExitBandMissed;
}

std::function<int()> setup_data(CLI::App& sub) {
  auto args = std::make_shared<DataArgs>();
  sub.add_option("config", args->config, "Experiment config (YAML); only its data: section is read")
      ->required();
  sub.add_option("--compare", args->compare,
                 "Split prefix of a reference corpus (e.g. ../shared/data/phoenix14t_sample/train): "
                 "check the config's train split against it (docs/data.md bands)");
  sub.add_option("--set", args->overrides,
                 "Override a config key: data.skip_frames=2 (value parsed as YAML)");
  return [args] {
    ConfigNode root = ConfigNode::load_file(args->config);
    for (const auto& o : args->overrides) root.apply_override(o);
    DataConfig cfg = DataConfig::from_config(root);
    std::printf(
        "data: %s (src %s, trg %s, files %s, gloss %s, gloss_cleanup %s, skip_frames %d, max_sent_length "
        "%d on train)\n",
        args->config.c_str(), cfg.src.c_str(), cfg.trg.c_str(), cfg.files.c_str(), cfg.gloss.c_str(),
        gloss_cleanup_name(cfg.gloss_cleanup), cfg.skip_frames, cfg.max_sent_length);
    std::vector<Split> splits;
    std::vector<CorpusStats> stats;
    std::vector<std::string> headers;
    for (const char* name : {"train", "dev", "test"}) {
      LoadReport rep;
      splits.push_back(cfg.load(name, &rep));
      print_split_line(splits.back(), rep);
      stats.push_back(compute_stats(splits.back(), cfg.src));
      headers.push_back(name);
    }
    print_vocabularies(cfg, splits);
    if (!args->compare.empty()) {
      if (!exists(split_file(args->compare, cfg.trg)))
        throw DataError(split_file(args->compare, cfg.trg) +
                        ": --compare wants a split prefix without extension, e.g. "
                        "../shared/data/phoenix14t_sample/train");
      return run_compare(cfg, args->compare, splits, stats, headers);
    }
    std::printf("\n");
    print_stats(stats, headers);
    return 0;
  };
}

MOMP_REGISTER(Command, "data", Command{30, "Load, validate and describe a config's data splits", setup_data});

}  // namespace
}  // namespace momp
