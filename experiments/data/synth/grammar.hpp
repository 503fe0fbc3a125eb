// A small German weather-report grammar for the synth-quickstart corpus: text/gloss pairs in
// the PHOENIX14T style, the text in spoken German word order (lowercased, tokenised, final
// " ."), the glosses in sign-language order (time, place, then the weather), e.g.
//   "morgen regnet es im norden ."  <->  "MORGEN NORD REGEN".
// It lets the project run end to end with nothing but its own repository.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace momp::synth {

struct SentencePair {
  std::string text, gloss;
};

/// One sentence drawn from the grammar with `seed` (deterministic).
SentencePair weather_sentence(uint64_t seed);

/// `sizes[i]` distinct sentences per split (no sentence is in two splits), deterministic in
/// `seed`. Throws ConfigError when the grammar cannot supply that many distinct sentences.
std::vector<std::vector<SentencePair>> weather_corpus(const std::vector<int>& sizes, uint64_t seed);

}  // namespace momp::synth
