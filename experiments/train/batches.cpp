#include "experiments/train/batches.hpp"

#include <algorithm>
#include <numeric>

#include "core/error.hpp"
#include "core/host_rng.hpp"

namespace momp {

namespace {

constexpr size_t kPoolBatches = 100;  // PT's (torchtext's) pool of 100 batches

}  // namespace

TrainBatches::TrainBatches(std::vector<size_t> src_lengths, size_t batch_size, uint64_t seed, bool shuffle)
    : lengths_(std::move(src_lengths)), batch_size_(batch_size), seed_(seed), shuffle_(shuffle) {
  MOMP_CHECK(!lengths_.empty() && batch_size_ >= 1, "TrainBatches: no sequences or batch size 0");
}

size_t TrainBatches::batches_per_epoch() const { return (lengths_.size() + batch_size_ - 1) / batch_size_; }

std::vector<std::vector<size_t>> TrainBatches::epoch(uint64_t epoch) const {
  std::vector<size_t> order(lengths_.size());
  std::iota(order.begin(), order.end(), 0);
  // One stream per epoch, so epoch e never depends on how many numbers earlier epochs drew.
  HostRng rng(seed_ * 0x9E3779B97F4A7C15ull + epoch + 1);
  if (shuffle_) shuffle_with(order, rng);
  auto by_length = [&](size_t a, size_t b) { return lengths_[a] < lengths_[b]; };
  std::vector<std::vector<size_t>> batches;
  const size_t pool = kPoolBatches * batch_size_;
  for (size_t first = 0; first < order.size(); first += pool) {
    auto begin = order.begin() + (std::ptrdiff_t)first;
    auto end = order.begin() + (std::ptrdiff_t)std::min(order.size(), first + pool);
    if (shuffle_) std::stable_sort(begin, end, by_length);
    for (auto b = begin; b < end; b += (std::ptrdiff_t)std::min<size_t>(batch_size_, (size_t)(end - b)))
      batches.emplace_back(b, b + (std::ptrdiff_t)std::min<size_t>(batch_size_, (size_t)(end - b)));
  }
  if (shuffle_) shuffle_with(batches, rng);
  for (auto& b : batches)
    std::stable_sort(b.begin(), b.end(), [&](size_t x, size_t y) { return lengths_[x] > lengths_[y]; });
  return batches;
}

}  // namespace momp
