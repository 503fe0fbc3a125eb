#include "experiments/data/run_vocabularies.hpp"

#include "experiments/data/pt_loader.hpp"

namespace momp {

RunVocabularies load_run_vocabularies(const DataConfig& cfg) {
  const std::string train = cfg.prefix("train");
  const bool src_is_gloss = cfg.src == "gloss";
  std::string src_file = split_file(train, src_is_gloss ? cfg.gloss : "text");
  std::string gloss_file = split_file(train, cfg.gloss);
  Vocabulary source = cfg.src_vocab.empty()
                          ? Vocabulary::build(Vocabulary::Kind::source, read_lines(src_file, src_is_gloss))
                          : Vocabulary::load(cfg.src_vocab, Vocabulary::Kind::source);
  Vocabulary gloss = cfg.gloss_vocab.empty()
                         ? Vocabulary::build(Vocabulary::Kind::gloss, read_lines(gloss_file, true))
                         : Vocabulary::load(cfg.gloss_vocab, Vocabulary::Kind::gloss);
  std::string origin = "source " + (cfg.src_vocab.empty() ? "built from " + src_file : cfg.src_vocab) +
                       ", gloss " + (cfg.gloss_vocab.empty() ? "built from " + gloss_file : cfg.gloss_vocab);
  return {std::move(source), std::move(gloss), origin};
}

}  // namespace momp
