// Token vocabularies built from train (docs/design.md, Vocabularies and corpus files):
//  - source (docs/model.md, Source vocabulary): <unk>=0, <pad>=1, <s>=2, </s>=3, then tokens;
//    encode appends </s>;
//  - CTC gloss (docs/model.md, Gloss vocabulary (CTC)): <si>=0 (the CTC blank), <unk>=1, <pad>=2,
//    then glosses; no BOS/EOS.
// Tokens follow the specials by frequency, descending, ties alphabetical (byte order), min_freq 1.
// Files hold one token per line, specials included, so a vocabulary file is the whole table.
#pragma once
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace momp {

class Vocabulary {
 public:
  enum class Kind { source, gloss };
  /// An empty source vocabulary: a placeholder until one is built or loaded into it.
  Vocabulary() : kind_(Kind::source) {}

  /// Builds from line-per-sequence strings (whitespace-separated tokens). Gloss lines are used
  /// as given: clean raw annotation first (the loader with data.gloss_cleanup: phoenix and
  /// read_lines(..., true) do).
  static Vocabulary build(Kind kind, const std::vector<std::string>& lines, int min_freq = 1);
  /// Reads a file of one token per line. The specials of `kind` come first whether or not the
  /// file lists them (JoeyNMT's rule); an empty line or a repeated token is a DataError
  /// naming file:line.
  static Vocabulary load(const std::string& path, Kind kind);
  /// Writes one token per line, specials first, atomically (write_file_atomic; OutputError
  /// naming the file when it cannot be written).
  void save(const std::string& path) const;

  Kind kind() const { return kind_; }
  size_t size() const { return tokens_.size(); }
  /// Number of specials at the front (4 source, 3 gloss).
  size_t specials() const;
  const std::vector<std::string>& tokens() const { return tokens_; }
  const std::string& token(int32_t id) const { return tokens_.at(static_cast<size_t>(id)); }
  /// Id of a token, unk() when it is not in the vocabulary.
  int32_t index(const std::string& token) const;
  bool contains(const std::string& token) const { return ids_.count(token) != 0; }

  int32_t unk() const { return kind_ == Kind::source ? 0 : 1; }
  int32_t pad() const { return kind_ == Kind::source ? 1 : 2; }
  int32_t bos() const { return kind_ == Kind::source ? 2 : -1; }   ///< source only
  int32_t eos() const { return kind_ == Kind::source ? 3 : -1; }   ///< source only
  int32_t blank() const { return kind_ == Kind::gloss ? 0 : -1; }  ///< gloss only (<si>)

  /// Token ids of a line; the source kind appends </s>.
  std::vector<int32_t> encode(const std::string& line) const;
  /// Tokens of ids, specials included, joined with spaces.
  std::string decode(const std::vector<int32_t>& ids) const;

  static const std::vector<std::string>& special_tokens(Kind kind);

 private:
  explicit Vocabulary(Kind kind) : kind_(kind) {}
  void add(const std::string& token);

  Kind kind_;
  std::vector<std::string> tokens_;
  std::unordered_map<std::string, int32_t> ids_;
};

}  // namespace momp
