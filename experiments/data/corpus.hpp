// In-memory corpus in the Progressive Transformers layout (docs/model.md, Corpus files):
// line-parallel sentences, glosses, sequence ids and skeleton frames of 151 values (150 joints +
// counter). The loader (pt_loader) fills it from files; the synthetic renderer (synth/) produces it
// and writes it with write_pt_split. Both sides agree on this struct only.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace momp {

constexpr int kJoints = 50;
constexpr int kJointValues = 150;  ///< 50 joints x (x, y, z)
constexpr int kFrameValues = 151;  ///< joints + counter

struct Sequence {
  std::string id;     ///< .files line, e.g. train/11August_2010_Wednesday_tagesschau-1
  std::string text;   ///< .text line (German, lowercased, tokenised)
  std::string gloss;  ///< .gloss line as loaded (data.gloss_cleanup; docs/model.md, Gloss clean-up)
  size_t frames = 0;
  std::vector<float> values;  ///< frames * 151, frame-major
  /// Synthetic corpora only (.prims): per frame primitive id and gloss position, -1 for
  /// rest and transitions (docs/data.md). Empty for real data.
  std::vector<int> prim, prim_gloss_pos;

  const float* frame(size_t t) const { return values.data() + t * kFrameValues; }
};

struct Split {
  std::string name;    ///< train, dev or test
  std::string prefix;  ///< path prefix without extension
  std::vector<Sequence> sequences;
  /// Frames of the longest sequence (0 for an empty split).
  size_t max_frames() const {
    size_t n = 0;
    for (const Sequence& q : sequences) n = q.frames > n ? q.frames : n;
    return n;
  }
};

/// Pointers to the first n sequences of `seqs` (all when n is larger), in order: what the
/// readers of many sequences (back-translation) take.
inline std::vector<const Sequence*> sequence_pointers(const std::vector<Sequence>& seqs,
                                                      size_t n = SIZE_MAX) {
  std::vector<const Sequence*> out;
  for (size_t i = 0; i < seqs.size() && i < n; ++i) out.push_back(&seqs[i]);
  return out;
}

}  // namespace momp
