// Deterministic random numbers and hashing for the synthetic renderer.
// splitmix64 seeds, xoshiro256** draws, FNV-1a hashes gloss strings. Everything here uses
// integer arithmetic and IEEE +, -, *, / only, so the same seed gives the same bits with every
// standard library (std:: distributions differ between libstdc++ and libc++; we use none).
#pragma once
#include <cstdint>
#include <string>

namespace momp::synth {

/// One splitmix64 step: advances `state` and returns the next output.
inline uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// FNV-1a, 64 bit, continuing from `h` (so keys can be chained).
inline uint64_t fnv1a64(const std::string& s, uint64_t h = 1469598103934665603ull) {
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

/// Combines two keys into one well-mixed seed (order matters).
inline uint64_t mix_keys(uint64_t a, uint64_t b) {
  uint64_t s = a ^ (b * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull);
  splitmix64(s);
  return splitmix64(s);
}

/// xoshiro256** seeded through splitmix64. Copyable: a copy replays the same stream.
class Rng {
 public:
  explicit Rng(uint64_t seed) {
    for (auto& w : s_) w = splitmix64(seed);
  }
  uint64_t next() {
    const uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [0, n), n > 0.
  int below(int n) { return int(uniform() * n); }
  /// True with probability p.
  bool chance(double p) { return uniform() < p; }
  /// Approximately standard normal: the Irwin-Hall sum of 4 uniforms, rescaled to variance 1
  /// (tails cut at +-3.46). Arithmetic only, so it is bit-identical everywhere.
  double normal() {
    double s = uniform() + uniform() + uniform() + uniform() - 2.0;
    return s * 1.7320508075688772;  // var of the sum is 4/12
  }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
};

}  // namespace momp::synth
