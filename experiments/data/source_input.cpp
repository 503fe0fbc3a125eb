#include "experiments/data/source_input.hpp"

#include "core/error.hpp"
#include "experiments/data/gloss_clean.hpp"

namespace momp {

namespace {

/// Lower (or upper) case of ASCII letters and of the UTF-8 umlauts: Ä Ö Ü are C3 84/96/9C, ä ö ü
/// C3 A4/B6/BC (the lead byte C3 starts no other German letter pair that this would touch).
std::string change_case(const std::string& s, bool lower) {
  std::string out = s;
  for (size_t i = 0; i < out.size(); ++i) {
    unsigned char c = (unsigned char)out[i];
    if (lower && c >= 'A' && c <= 'Z') out[i] = (char)(c - 'A' + 'a');
    if (!lower && c >= 'a' && c <= 'z') out[i] = (char)(c - 'a' + 'A');
    if (c == 0xc3 && i + 1 < out.size()) {
      const unsigned char d = (unsigned char)out[i + 1];
      const bool upper_umlaut = d == 0x84 || d == 0x96 || d == 0x9c,
                 lower_umlaut = d == 0xa4 || d == 0xb6 || d == 0xbc;
      if (lower && upper_umlaut) out[i + 1] = (char)(d + 0x20);
      if (!lower && lower_umlaut) out[i + 1] = (char)(d - 0x20);
      ++i;
    }
  }
  return out;
}

std::string join(const std::vector<std::string>& tokens) {
  std::string out;
  for (const auto& t : tokens) out += (out.empty() ? "" : " ") + t;
  return out;
}

}  // namespace

std::string normalise_source_input(const std::string& line, const std::string& src, GlossCleanup cleanup) {
  std::string out;
  if (src == "text") {
    // The corpus has no punctuation but the sentence-final " .": . ! ? end a sentence, the
    // rest is dropped.
    std::string spaced;
    for (char c : change_case(line, true)) {
      if (c == '.' || c == '!' || c == '?')
        spaced += " . ";
      else if (std::string(",;:\"()").find(c) != std::string::npos)
        spaced += ' ';
      else
        spaced += c;
    }
    std::vector<std::string> tokens = split_tokens(spaced);
    if (!tokens.empty() && tokens.back() != ".") tokens.push_back(".");
    out = join(tokens);
  } else if (src == "gloss") {
    const std::string cleaned = cleanup == GlossCleanup::phoenix ? clean_phoenix_gloss(line) : line;
    out = join(split_tokens(change_case(cleaned, false)));
  } else {
    throw Error("source input: src must be 'text' or 'gloss', got '" + src + "'");
  }
  MOMP_REQUIRE(!split_tokens(out).empty() && out != ".", Error,
               "source input '" << line << "' has no word to translate");
  return out;
}

}  // namespace momp
