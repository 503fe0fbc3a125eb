// Device batches of a loaded split, the one way the trainer, `momp test` and the evaluators
// turn sequences into model inputs (docs/design.md, Tensors and padding): source ids with </s>
// padded with <pad>, teacher-forcing input frames 0..N-2, targets frames 1..N-1, CTC glosses.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "experiments/data/corpus.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "layers/model.hpp"

namespace momp {

/// The token ids of every sequence of a split, encoded once.
struct EncodedSplit {
  const Split* split = nullptr;
  std::vector<std::vector<int32_t>> src, gloss;  ///< gloss empty when the gloss vocabulary is
  int32_t src_pad = 1, gloss_pad = 2;
  size_t size() const { return src.size(); }
};

/// Encodes `split` (which must outlive the result); src_kind is data.src ("text" or "gloss").
/// Glosses are encoded when the gloss vocabulary has entries beyond its specials.
EncodedSplit encode_split(const Split& split, const RunVocabularies& vocabs, const std::string& src_kind);

/// One padded batch on the device.
struct DeviceBatch {
  std::vector<size_t> indices;  ///< sequences of the split, in batch order
  ModelBatch model;             ///< src, src_lengths, trg_input [B, N-1, F], trg_lengths
  LossTargets targets;          ///< frames [B, N-1, F], lengths, gloss, gloss_lengths
  size_t frames = 0;            ///< predicted frames (sum of trg_lengths)
};

/// Uploads the sequences `indices` of `enc` (every one needs at least two frames).
DeviceBatch upload_batch(Device& device, const EncodedSplit& enc, const std::vector<size_t>& indices);

/// Indices [first, first + n) clipped to the split: the evaluation order (file order).
std::vector<size_t> index_range(size_t first, size_t n, size_t size);

}  // namespace momp
