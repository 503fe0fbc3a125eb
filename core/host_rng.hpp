// Deterministic host random numbers (splitmix64), the same values on every platform: parameter
// initialisation, test inputs and benchmark data all draw from it.
#pragma once
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace momp {

/// Deterministic host random numbers (splitmix64): same values on every platform.
class HostRng {
 public:
  explicit HostRng(uint64_t seed) : state_(seed) {}
  uint64_t next();
  double uniform(double lo = 0.0, double hi = 1.0);
  std::vector<float> uniform_vector(size_t n, double lo = -1.0, double hi = 1.0);

 private:
  uint64_t state_;
};

/// Fisher-Yates shuffle of `v` drawing from `rng`: the same order on every platform (unlike
/// std::shuffle, whose algorithm the standard leaves open).
template <class T>
void shuffle_with(std::vector<T>& v, HostRng& rng) {
  for (size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[rng.next() % i]);
}

}  // namespace momp
