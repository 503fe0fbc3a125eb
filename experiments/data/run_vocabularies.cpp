#include "experiments/data/run_vocabularies.hpp"

#include <filesystem>

#include "experiments/data/pt_loader.hpp"

namespace momp {
namespace {

/// Builds what has no file from `train` (null only when both files are set).
RunVocabularies make_vocabularies(const DataConfig& cfg, const Split* train) {
  std::vector<std::string> src_lines, gloss_lines;
  std::string built;
  if (train) {
    for (const Sequence& seq : train->sequences) {
      src_lines.push_back(source_line(seq, cfg.src));
      gloss_lines.push_back(seq.gloss);
    }
    built = "built from the " + std::to_string(train->sequences.size()) + " sequences of " + train->prefix +
            " the length filter keeps";
  }
  Vocabulary source = cfg.src_vocab.empty() ? Vocabulary::build(Vocabulary::Kind::source, src_lines)
                                            : Vocabulary::load(cfg.src_vocab, Vocabulary::Kind::source);
  Vocabulary gloss = cfg.gloss_vocab.empty() ? Vocabulary::build(Vocabulary::Kind::gloss, gloss_lines)
                                             : Vocabulary::load(cfg.gloss_vocab, Vocabulary::Kind::gloss);
  std::string origin = cfg.src_vocab.empty() && cfg.gloss_vocab.empty()
                           ? "source and gloss " + built
                           : "source " + (cfg.src_vocab.empty() ? built : cfg.src_vocab) + ", gloss " +
                                 (cfg.gloss_vocab.empty() ? built : cfg.gloss_vocab);
  return {std::move(source), std::move(gloss), origin};
}

}  // namespace

RunVocabularies load_run_vocabularies(const DataConfig& cfg) {
  if (!cfg.src_vocab.empty() && !cfg.gloss_vocab.empty()) return make_vocabularies(cfg, nullptr);
  LoadOptions options = cfg.load_options("train");
  options.parse_values = false;  // which sequences survive the filter, not their values
  Split train = load_pt_split("train", cfg.prefix("train"), options);
  return make_vocabularies(cfg, &train);
}

RunVocabularies load_run_vocabularies(const DataConfig& cfg, const Split& train) {
  return make_vocabularies(cfg, &train);
}

RunVocabularies load_run_dir_vocabularies(const std::string& run_dir) {
  auto file = [&](const char* name) { return (std::filesystem::path(run_dir) / name).string(); };
  for (const char* name : {"src_vocab.txt", "gloss_vocab.txt"})
    if (!std::filesystem::exists(file(name)))
      throw Error(file(name) + ": missing; it is written by `momp train` into its run directory");
  RunVocabularies v;
  v.source = Vocabulary::load(file("src_vocab.txt"), Vocabulary::Kind::source);
  v.gloss = Vocabulary::load(file("gloss_vocab.txt"), Vocabulary::Kind::gloss);
  v.origin = "the run directory " + run_dir;
  return v;
}

}  // namespace momp
