// Gloss -> sign: every gloss maps deterministically (FNV-1a of the gloss and the lexicon seed)
// to 1-2 primitives with small per-gloss variations, so the same primitive appears in many
// glosses. The unique lexicon (control corpus) gives every gloss private primitives instead.
#pragma once
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "experiments/data/synth/primitives.hpp"

namespace momp::synth {

/// What the renderer needs for one gloss: its primitives (copies with this gloss's variation
/// applied; `id` is the label) and its non-manual head posture.
struct GlossSign {
  std::vector<Primitive> parts;
  double head_pitch = 0, head_roll = 0;  ///< offsets from the signer's posture (radians)
};

class Lexicon {
 public:
  /// Glosses draw 1..max_parts primitives from `inventory` (shared primitives).
  static Lexicon shared(std::vector<Primitive> inventory, uint64_t seed, int max_parts);
  /// Every gloss of `vocabulary` gets 1..max_parts primitives of its own, drawn freely; the
  /// label of part k of gloss number i (vocabulary order) is i * max_parts + k.
  static Lexicon unique(const std::vector<std::string>& vocabulary, uint64_t seed, int max_parts);

  /// The sign of `gloss`; the same answer on every call and thread. A unique lexicon throws
  /// DataError for a gloss outside its vocabulary.
  GlossSign sign(const std::string& gloss) const;

  bool is_unique() const { return unique_; }
  const std::vector<Primitive>& inventory() const { return inventory_; }
  /// Number of distinct labels the lexicon can emit.
  int label_count() const;

 private:
  Lexicon() = default;
  bool unique_ = false;
  uint64_t seed_ = 0;
  int max_parts_ = 2;
  std::vector<Primitive> inventory_;
  std::unordered_map<std::string, int> vocab_index_;
};

}  // namespace momp::synth
