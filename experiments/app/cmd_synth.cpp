// `momp synth CONFIG [--out DIR] [--seed N] [--force] [--threads N] [--set k=v]...`: renders the
// synthetic corpus of the config's `synth:` section into the PT files named by its `data:`
// section (docs/synth.md). With --out, every split goes to DIR/<basename of data.<split>> and
// DIR/config.yaml is written: the config with the data: prefixes made absolute, ready for
// `momp data DIR/config.yaml`. The output directory (DIR, else the one holding the data:
// prefixes) is written as a whole through a OneShotOutputDir (docs/outputs.md): locked against
// a concurrent `momp synth`, swapped into place only when every split is written, and a
// directory holding files momp synth did not write is refused without --force.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_output.hpp"
#include "core/config.hpp"
#include "experiments/app/command.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/pt_writer.hpp"
#include "experiments/data/synth/synth_corpus.hpp"

namespace momp {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct SynthArgs {
  std::string config, out;
  long seed = -1;
  bool force = false, list_primitives = false;
  int threads = -1;
  std::vector<std::string> overrides;
};

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

int run_synth(const SynthArgs& a) {
  const auto t_start = Clock::now();
  ConfigNode root = ConfigNode::load_file(a.config);
  for (const auto& o : a.overrides) root.apply_override(o);
  synth::SynthConfig cfg = synth::SynthConfig::from_node(root.section("synth"));
  if (a.seed >= 0) cfg.seed = uint64_t(a.seed);
  if (a.threads >= 0) cfg.threads = a.threads;

  if (a.list_primitives) {
    for (const auto& p : synth::make_inventory(cfg.primitives, cfg.seed))
      std::printf("%s\n", synth::describe(p).c_str());
    return 0;
  }

  // The output is one directory, written as a whole through a OneShotOutputDir
  // (docs/outputs.md): --out DIR, else the directory holding the data: prefixes. Split X is
  // DIR/<basename of data.X>. The data: section is checked as `momp data` will read it (keys,
  // ranges, no two splits on one prefix), since --out copies it into DIR/config.yaml.
  const ConfigNode data = root.section("data");
  DataConfig::from_node(data);
  std::vector<std::string> prefixes, names;
  for (const char* split : synth::kSplits) {
    const fs::path p = fs::path(data.require<std::string>(split)).lexically_normal();
    if (p.filename().empty() || p.filename() == "." || p.filename() == "..")
      data.fail(split, "expected a file prefix such as data/corpus/" + std::string(split));
    if (p.filename().string()[0] == '.')
      data.fail(split, "the prefix '" + p.filename().string() + "' would write hidden files (" +
                           p.filename().string() + ".text, ...); use a name such as " + split);
    for (const auto& n : names)
      if (n == p.filename().string()) data.fail(split, "two splits share the basename '" + n + "'");
    names.push_back(p.filename().string());
    prefixes.push_back(a.out.empty() ? p.string() : (fs::path(a.out) / p.filename()).string());
  }
  std::string out_dir = a.out;
  if (out_dir.empty()) {
    out_dir = fs::path(prefixes[0]).parent_path().string();
    for (size_t s = 0; s < prefixes.size(); ++s) {
      if (fs::path(prefixes[s]).parent_path() != fs::path(out_dir))
        data.fail(synth::kSplits[s],
                  "momp synth writes one directory as a whole, and the data: "
                  "prefixes are in different ones; pass --out DIR");
      if (out_dir.empty())
        data.fail(synth::kSplits[s],
                  "momp synth writes one directory as a whole, and this "
                  "prefix has none; use data/<corpus>/" +
                      std::string(synth::kSplits[s]) + " or pass --out DIR");
    }
  }
  // Locks DIR and refuses it when it holds files `momp synth` did not write (unless --force),
  // before anything is rendered.
  OneShotOutputDir out(out_dir, a.force, "synth");

  const auto sentences = synth::source_sentences(cfg);
  const synth::Lexicon lexicon = synth::make_lexicon(cfg, sentences);
  const auto signers = synth::make_signers(cfg.signers, cfg.seed);
  std::printf("momp synth: %s, seed %llu, %s, %d signers, noise %.2f, %.0f fps\n", cfg.corpus.c_str(),
              (unsigned long long)cfg.seed,
              lexicon.is_unique() ? "private primitives per gloss"
                                  : (std::to_string(cfg.primitives) + " shared primitives").c_str(),
              cfg.signers, cfg.noise, cfg.fps);

  for (size_t s = 0; s < synth::kSplits.size(); ++s) {
    const auto t0 = Clock::now();
    Split split = synth::render_split(cfg, synth::kSplits[s], sentences[s], lexicon, signers);
    const double t_render = seconds_since(t0);
    const auto t1 = Clock::now();
    write_pt_split(split, out.path(names[s]));
    size_t frames = 0, fmin = SIZE_MAX, fmax = 0;
    for (const auto& q : split.sequences) {
      frames += q.frames;
      fmin = std::min(fmin, q.frames);
      fmax = std::max(fmax, q.frames);
    }
    const size_t n = split.sequences.size();
    std::printf(
        "  %-5s %5zu sequences, frames/seq mean %.1f min %zu max %zu -> %s.* "
        "(render %.2f s, write %.2f s)\n",
        synth::kSplits[s], n, n ? double(frames) / n : 0.0, n ? fmin : 0, fmax, prefixes[s].c_str(), t_render,
        seconds_since(t1));
  }

  const std::string config_copy = a.out.empty() ? "" : (fs::path(a.out) / "config.yaml").string();
  if (!config_copy.empty()) {
    YAML::Node copy = YAML::Clone(root.yaml());
    for (size_t s = 0; s < synth::kSplits.size(); ++s)
      copy["data"][synth::kSplits[s]] = fs::absolute(prefixes[s]).lexically_normal().string();
    copy["synth"]["seed"] = (unsigned long long)cfg.seed;
    YAML::Emitter em;
    em << copy;
    std::ostringstream text;
    text << "# Written by `momp synth " << a.config << " --out " << a.out
         << "`: the data: prefixes point at this directory.\n"
         << em.c_str() << "\n";
    write_file_atomic(out.path("config.yaml"), text.str());
  }
  out.commit();
  std::printf("  wrote %s\n", out.dir().c_str());
  if (!config_copy.empty())
    std::printf("  config with these data: paths: %s (momp data %s)\n", config_copy.c_str(),
                config_copy.c_str());
  std::printf("done in %.2f s\n", seconds_since(t_start));
  return 0;
}

std::function<int()> setup_synth(CLI::App& sub) {
  auto a = std::make_shared<SynthArgs>();
  sub.add_option("config", a->config, "experiment config with synth: and data: sections")->required();
  sub.add_option("--out", a->out,
                 "output directory: splits go to DIR/<basename of data.train|dev|test> and "
                 "DIR/config.yaml points at them (default: the data: prefixes themselves)");
  sub.add_option("--seed", a->seed, "override synth.seed")->check(CLI::Range(0L, (long)INT64_MAX));
  sub.add_option("--threads", a->threads, "override synth.threads (0 = all hardware threads)")
      ->check(CLI::Range(0, 1024));
  sub.add_flag("--force", a->force, "replace an output directory that holds files momp synth did not write");
  sub.add_flag("--list-primitives", a->list_primitives, "print the shared primitive inventory and exit");
  sub.add_option("--set", a->overrides, "override a config key, e.g. --set synth.limit=100");
  return [a] { return run_synth(*a); };
}

MOMP_REGISTER(Command, "synth",
              Command{40, "Render a synthetic signing corpus (PT files + primitive labels)", setup_synth});

}  // namespace
}  // namespace momp
