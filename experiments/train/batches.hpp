// Training batches as Progressive Transformers makes them (docs/model.md, Batching), seeded so
// a resumed run sees the same batches: each epoch the train split is shuffled, cut into pools
// of 100 x batch_size sentences, each pool sorted by source length and cut into batches, the
// batch order shuffled, and each batch sorted by source length, descending. An epoch's batches
// are a function of (seed, epoch) only.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace momp {

class TrainBatches {
 public:
  /// src_lengths: source tokens of each training sequence.
  TrainBatches(std::vector<size_t> src_lengths, size_t batch_size, uint64_t seed, bool shuffle);
  /// The batches of epoch `epoch` (0-based): sequence indices, every sequence once.
  std::vector<std::vector<size_t>> epoch(uint64_t epoch) const;
  size_t batches_per_epoch() const;

 private:
  std::vector<size_t> lengths_;
  size_t batch_size_;
  uint64_t seed_;
  bool shuffle_;
};

}  // namespace momp
