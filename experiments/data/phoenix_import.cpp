#include "experiments/data/phoenix_import.hpp"

#include <filesystem>
#include <fstream>

#include "core/error.hpp"
#include "experiments/data/source_input.hpp"

namespace momp {

namespace fs = std::filesystem;

namespace {
constexpr const char* kHeader = "name|video|start|end|speaker|orth|translation";

std::vector<std::string> split_bars(const std::string& line) {
  std::vector<std::string> out(1);
  for (char c : line) {
    if (c == '|')
      out.emplace_back();
    else
      out.back() += c;
  }
  return out;
}

/// Tokens joined by single spaces (the release has some double spaces and trailing blanks).
std::string single_spaced(const std::string& s) {
  std::string out, word;
  for (char c : s + " ") {
    if (c == ' ' || c == '\t' || c == '\r') {
      if (!word.empty()) out += (out.empty() ? "" : " ") + word;
      word.clear();
    } else {
      word += c;
    }
  }
  return out;
}
}  // namespace

std::vector<PhoenixAnnotation> read_phoenix_csv(const std::string& path) {
  MOMP_REQUIRE(!fs::is_directory(path), DataError, path << ": is a directory, expected a corpus CSV file");
  std::ifstream in(path);
  MOMP_REQUIRE(in, DataError, path << ": cannot open");
  std::string line;
  MOMP_REQUIRE(std::getline(in, line), DataError, path << ": empty, expected the header '" << kHeader << "'");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  MOMP_REQUIRE(line == kHeader, DataError,
               path << ":1: header '" << line << "', expected '" << kHeader
                    << "' (PHOENIX-2014-T.<split>.corpus.csv of the official release)");
  std::vector<PhoenixAnnotation> rows;
  for (size_t number = 2; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const std::vector<std::string> f = split_bars(line);
    MOMP_REQUIRE(
        f.size() == 7, DataError,
        path << ":" << number << ": " << f.size() << " '|'-separated fields, expected 7 (" << kHeader << ")");
    PhoenixAnnotation a{single_spaced(f[0]), single_spaced(f[5]), single_spaced(f[6])};
    for (const auto& [value, field] : {std::pair<const std::string*, const char*>{&a.name, "name"},
                                       {&a.orth, "orth"},
                                       {&a.translation, "translation"}})
      MOMP_REQUIRE(!value->empty(), DataError, path << ":" << number << ": empty " << field);
    rows.push_back(a);
  }
  MOMP_REQUIRE(!rows.empty(), DataError, path << ": no sentences after the header");
  return rows;
}

std::string find_phoenix_csv(const std::string& release, const std::string& split) {
  const std::string name = "PHOENIX-2014-T." + split + ".corpus.csv";
  std::string tried;
  for (const fs::path& dir : {fs::path(release), fs::path(release) / "annotations" / "manual",
                              fs::path(release) / "PHOENIX-2014-T" / "annotations" / "manual"}) {
    const fs::path p = dir / name;
    if (fs::is_regular_file(p)) return p.string();
    tried += "\n  " + p.string();
  }
  throw Error(release + ": no " + name + " in the release; looked for:" + tried);
}

ImportedSplit import_phoenix_split(const std::vector<PhoenixAnnotation>& rows, const std::string& split) {
  ImportedSplit out;
  for (const PhoenixAnnotation& a : rows) {
    out.text.push_back(normalise_source_input(a.translation, "text", GlossCleanup::none));
    out.gloss.push_back(a.orth);
    out.files.push_back(split + "/" + a.name);
  }
  return out;
}

}  // namespace momp
