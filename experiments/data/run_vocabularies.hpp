// The one way a run gets its vocabularies (describe, `momp data`, and the trainer when it
// comes): from data.src_vocab / data.gloss_vocab when set, else built as PT builds them, from
// the train sequences that survive the loader's train filters (max_sent_length on source tokens
// and on the frames kept after skip_frames; frameless lines skipped). The filter is the
// loader's own (load_pt_split), so the two never disagree; the gloss lines are the lines as
// loaded (data.gloss_cleanup).
#pragma once
#include "experiments/data/data_config.hpp"
#include "experiments/data/vocabulary.hpp"

namespace momp {

struct RunVocabularies {
  Vocabulary source;   ///< docs/model.md, Source vocabulary
  Vocabulary gloss;    ///< docs/model.md, Gloss vocabulary (CTC): blank 0
  std::string origin;  ///< where they came from, for logs
};

/// For callers without the loaded train split (describe): reads train's text, gloss and files
/// and only counts the values of its skels lines (LoadOptions::parse_values = false), so no
/// float is parsed. Reads no corpus file when both vocabulary files are set.
RunVocabularies load_run_vocabularies(const DataConfig& cfg);

/// The same from the train split the caller has loaded already: `train` as cfg.load("train")
/// gives it (length-filtered), so nothing is read again.
RunVocabularies load_run_vocabularies(const DataConfig& cfg, const Split& train);

/// A trained run's own vocabularies: <run_dir>/src_vocab.txt and gloss_vocab.txt, which `momp
/// train` writes (an Error naming a missing one and what writes it).
RunVocabularies load_run_dir_vocabularies(const std::string& run_dir);

}  // namespace momp
