// Progressive Transformers corpus loader (docs/model.md, Corpus files; docs/data.md): reads the
// line-parallel files X.text, X.gloss, X.files, X.skels (and X.prims from synthetic corpora) into a
// Split. Skeleton values are parsed straight from a buffered stream, so memory stays near the size
// of the floats kept; a line of text is never held. Every error is a DataError naming file:line.
#pragma once
#include <cstddef>
#include <string>
#include <vector>

#include "experiments/data/corpus.hpp"

namespace momp {

/// What the loader does to each gloss line (data.gloss_cleanup).
enum class GlossCleanup {
  none,    ///< the line as written (PT-format files are already clean; PT keeps their repeats)
  phoenix  ///< clean_phoenix_gloss, for the raw PHOENIX annotation
};

/// The data.gloss_cleanup spelling: "none" or "phoenix".
inline const char* gloss_cleanup_name(GlossCleanup c) {
  return c == GlossCleanup::phoenix ? "phoenix" : "none";
}

struct LoadOptions {
  /// Which field is the source: "text" (T2P, read from X.text) or "gloss" (G2P, the gloss file).
  std::string src = "text";
  std::string trg = "skels";    ///< skeleton file extension
  std::string files = "files";  ///< sequence-id file extension; "" = not read
  /// Gloss file extension (CTC target; also the source when src is "gloss"); "" = not read.
  std::string gloss = "gloss";
  /// false: only the skeleton file is required, the others are read when present (reference
  /// corpora for `momp data --compare`)
  bool require_all = true;
  bool text_if_present = true;   ///< read X.text when src is not "text" and the file exists
  bool prims_if_present = true;  ///< read X.prims when it exists
  int skip_frames = 1;           ///< keep frames 0, k, 2k, ... (PT skip_frames)
  int max_sent_length = 300;     ///< with length_filter: drop if source tokens or frames exceed it
  bool length_filter = false;    ///< PT filters train only
  GlossCleanup gloss_cleanup = GlossCleanup::none;
  /// false: count each skels line's values instead of parsing them. Frames, the skip of
  /// frameless lines and the length filter work as usual, Sequence::values stays empty and a
  /// non-number goes unnoticed: for callers that need only which sequences a split keeps (the
  /// vocabularies, run_vocabularies.hpp), at a fraction of the parse time.
  bool parse_values = true;
};

/// What load_pt_split saw besides the kept sequences.
struct LoadReport {
  size_t lines = 0;          ///< lines in each file
  size_t skipped_empty = 0;  ///< skels lines with 0 or 1 value: skipped, as PT does
  size_t dropped_long = 0;   ///< removed by the max_sent_length filter
  bool has_text = false, has_gloss = false, has_files = false, has_prims = false;
};

/// Loads `<prefix>.<ext>` files into a Split named `name`. Values get +1e-8 (as PT's loader),
/// glosses are kept as written or cleaned (options.gloss_cleanup). Throws DataError (file and 1-based line)
/// on: a missing file, files with different line counts, a value count not a multiple of 151, a non-number,
/// NaN/Inf, a malformed .prims token or count, and a split left empty.
Split load_pt_split(const std::string& name, const std::string& prefix, const LoadOptions& options,
                    LoadReport* report = nullptr);

/// The source line of a sequence: its text for src "text", its gloss for src "gloss".
const std::string& source_line(const Sequence& seq, const std::string& src);

/// Whitespace-separated tokens of a line.
std::vector<std::string> split_tokens(const std::string& line);
size_t count_tokens(const std::string& line);

/// Every line of a small line-per-sequence file (X.text, X.gloss), trimmed; glosses cleaned when
/// `clean_gloss`. Throws DataError when the file cannot be opened.
std::vector<std::string> read_lines(const std::string& path, bool clean_gloss);

/// `<prefix>.<ext>`.
inline std::string split_file(const std::string& prefix, const std::string& ext) {
  return prefix + "." + ext;
}

}  // namespace momp
