// Counter-based RNG (Philox4x32-10, Salmon et al. 2011) for dropout, noise and sampling.
// A value depends only on (seed, step, op, index), so any random op replays exactly on resume
// and no state lives on the device. core/rng.hpp has the same function on the host for tests.
// Key = seed (64 bits). Counter = (index / 4, op, step low, step high); each call gives 4 values.
#ifndef MOMP_PHILOX_H
#define MOMP_PHILOX_H

inline uint4 philox4x32_10(uint4 ctr, uint2 key) {
  const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  for (int r = 0; r < 10; ++r) {
    const uint hi0 = mul_hi(M0, ctr.x), lo0 = M0 * ctr.x;
    const uint hi1 = mul_hi(M1, ctr.z), lo1 = M1 * ctr.z;
    ctr = (uint4)(hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0);
    key.x += W0;
    key.y += W1;
  }
  return ctr;
}

// The 4 raw values for element block `block` of op `op` at `step` with `seed`.
inline uint4 momp_random4(const ulong seed, const ulong step, const uint op, const uint block) {
  return philox4x32_10((uint4)(block, op, (uint)step, (uint)(step >> 32)),
                       (uint2)((uint)seed, (uint)(seed >> 32)));
}

// Uniform in (0, 1]: never 0, so log() is safe for Box-Muller.
inline float momp_uniform(const uint bits) { return ((float)(bits >> 8) + 1.0f) * (1.0f / 16777216.0f); }

// The value for element i: component i % 4 of block i / 4.
inline uint momp_random_at(const ulong seed, const ulong step, const uint op, const uint i) {
  const uint4 r = momp_random4(seed, step, op, i >> 2);
  const uint c = i & 3u;
  return c == 0 ? r.x : (c == 1 ? r.y : (c == 2 ? r.z : r.w));
}

#endif
