// Source and CTC gloss vocabularies (docs/model.md, Source vocabulary and Gloss vocabulary (CTC)).
#include "experiments/data/vocabulary.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/atomic_output.hpp"
#include "core/error.hpp"

namespace momp {

const std::vector<std::string>& Vocabulary::special_tokens(Kind kind) {
  static const std::vector<std::string> source = {"<unk>", "<pad>", "<s>", "</s>"};
  static const std::vector<std::string> gloss = {"<si>", "<unk>", "<pad>"};
  return kind == Kind::source ? source : gloss;
}

size_t Vocabulary::specials() const { return special_tokens(kind_).size(); }

void Vocabulary::add(const std::string& token) {
  ids_.emplace(token, static_cast<int32_t>(tokens_.size()));
  tokens_.push_back(token);
}

Vocabulary Vocabulary::build(Kind kind, const std::vector<std::string>& lines, int min_freq) {
  std::map<std::string, long> counts;  // ordered: alphabetical before the stable frequency sort
  for (const auto& line : lines) {
    std::istringstream in(line);
    for (std::string t; in >> t;) ++counts[t];
  }
  std::vector<std::pair<std::string, long>> sorted(counts.begin(), counts.end());
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  Vocabulary v(kind);
  for (const auto& s : special_tokens(kind)) v.add(s);
  for (const auto& [token, count] : sorted)
    if (count >= min_freq && !v.contains(token)) v.add(token);
  return v;
}

Vocabulary Vocabulary::load(const std::string& path, Kind kind) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw DataError(path + ": is a directory, expected a vocabulary file");
  std::ifstream in(path);
  if (!in) throw DataError(path + ": cannot open the vocabulary file");
  Vocabulary v(kind);
  const auto& specials = special_tokens(kind);
  for (const auto& s : specials) v.add(s);
  size_t line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line.find_first_of(" \t") != std::string::npos)
      throw DataError(path + ":" + std::to_string(line_no) + ": expected one token per line, got '" + line +
                      "'");
    bool special = std::find(specials.begin(), specials.end(), line) != specials.end();
    if (special) {
      // Listed specials must sit at their own index, so ids never shift.
      if (line_no > specials.size() || specials[line_no - 1] != line)
        throw DataError(path + ":" + std::to_string(line_no) + ": special '" + line +
                        "' out of place; the file must start with the specials in order");
      continue;
    }
    if (v.contains(line))
      throw DataError(path + ":" + std::to_string(line_no) + ": token '" + line +
                      "' repeats an earlier entry (id " + std::to_string(v.index(line)) + ")");
    v.add(line);
  }
  return v;
}

void Vocabulary::save(const std::string& path) const {
  std::string text;
  for (const auto& t : tokens_) text += t + '\n';
  write_file_atomic(path, text);  // OutputError naming the path on failure
}

int32_t Vocabulary::index(const std::string& token) const {
  auto it = ids_.find(token);
  return it == ids_.end() ? unk() : it->second;
}

std::vector<int32_t> Vocabulary::encode(const std::string& line) const {
  std::vector<int32_t> ids;
  std::istringstream in(line);
  for (std::string t; in >> t;) ids.push_back(index(t));
  if (kind_ == Kind::source) ids.push_back(eos());
  return ids;
}

std::string Vocabulary::decode(const std::vector<int32_t>& ids) const {
  std::string out;
  for (int32_t id : ids) {
    if (!out.empty()) out += ' ';
    out +=
        (id >= 0 && static_cast<size_t>(id) < tokens_.size()) ? tokens_[id] : "<?" + std::to_string(id) + ">";
  }
  return out;
}

}  // namespace momp
