// The official RWTH-PHOENIX-Weather-2014T release's annotations into the corpus files momp reads
// (docs/data.md, Importing PHOENIX14T): PHOENIX-2014-T.{train,dev,test}.corpus.csv, one header
// line `name|video|start|end|speaker|orth|translation` and one sentence per line, become
// X.text (the translation, normalised as the PHOENIX14T text files are: lowercased, a final
// " ."), X.gloss (the orth annotation as written: raw glosses, cleaned on load with
// data.gloss_cleanup: phoenix or by `momp synth`), and X.files (`<split>/<name>`).
#pragma once
#include <string>
#include <vector>

namespace momp {

struct PhoenixAnnotation {
  std::string name, orth, translation;
};

/// The rows of one corpus CSV; a DataError naming file:line for a wrong header, a line with
/// other than 7 '|'-separated fields, or an empty name, orth or translation.
std::vector<PhoenixAnnotation> read_phoenix_csv(const std::string& path);

/// The CSV of `split` under `release`: the release folder itself, or its
/// annotations/manual/ or PHOENIX-2014-T/annotations/manual/ folder (the release's layout). An
/// Error listing the places looked in when none holds it.
std::string find_phoenix_csv(const std::string& release, const std::string& split);

/// The three files' lines of one split, in the CSV's order.
struct ImportedSplit {
  std::vector<std::string> text, gloss, files;
};
ImportedSplit import_phoenix_split(const std::vector<PhoenixAnnotation>& rows, const std::string& split);

}  // namespace momp
