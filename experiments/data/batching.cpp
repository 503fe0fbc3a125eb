// Host-side padding of frame and token batches.
#include "experiments/data/batching.hpp"

#include <algorithm>
#include <cstring>

#include "core/error.hpp"

namespace momp {

PaddedFrames pad_frames(const std::vector<const Sequence*>& seqs) {
  PaddedFrames p;
  p.batch = seqs.size();
  for (const Sequence* s : seqs) {
    MOMP_REQUIRE(s->values.size() == s->frames * kFrameValues, ShapeError,
                 "pad_frames: sequence '" << s->id << "' has " << s->values.size() << " values for "
                                          << s->frames << " frames");
    p.max_frames = std::max(p.max_frames, s->frames);
  }
  p.values.assign(p.batch * p.max_frames * kFrameValues, 0.0f);
  p.lengths.resize(p.batch);
  for (size_t b = 0; b < p.batch; ++b) {
    const Sequence& s = *seqs[b];
    p.lengths[b] = static_cast<int32_t>(s.frames);
    if (s.frames) std::memcpy(p.frame(b, 0), s.values.data(), s.values.size() * sizeof(float));
  }
  return p;
}

PaddedFrames pad_frames(const Split& split, const std::vector<size_t>& indices) {
  std::vector<const Sequence*> seqs;
  seqs.reserve(indices.size());
  for (size_t i : indices) {
    MOMP_REQUIRE(i < split.sequences.size(), ShapeError,
                 "pad_frames: index " << i << " past the " << split.sequences.size()
                                      << " sequences of split '" << split.name << "'");
    seqs.push_back(&split.sequences[i]);
  }
  return pad_frames(seqs);
}

PaddedTokens pad_tokens(const std::vector<std::vector<int32_t>>& seqs, int32_t pad_id) {
  PaddedTokens p;
  p.batch = seqs.size();
  for (const auto& s : seqs) p.max_tokens = std::max(p.max_tokens, s.size());
  p.ids.assign(p.batch * p.max_tokens, pad_id);
  p.lengths.resize(p.batch);
  for (size_t b = 0; b < p.batch; ++b) {
    p.lengths[b] = static_cast<int32_t>(seqs[b].size());
    std::copy(seqs[b].begin(), seqs[b].end(), p.ids.begin() + static_cast<long>(b * p.max_tokens));
  }
  return p;
}

}  // namespace momp
