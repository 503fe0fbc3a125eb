// Counter-based RNG (Philox4x32-10, Salmon et al. 2011) for dropout, noise and sampling.
// A value depends only on (seed, step, op, index), so any random op replays exactly on resume
// and no state lives on the device. core/rng.hpp has the same function on the host for tests.
// Key = seed (64 bits). Counter = (index / 4, op, step low, step high); each call gives 4 values.
#ifndef MOMP_PHILOX_H
#define MOMP_PHILOX_H

inline uint4 philox4x32_10(uint4 ctr, uint2 key) {
  const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  for (int r = 0; r < 10; ++r) {
    // 32x32 -> 64-bit products; PoCL's mul_hi is about 4x slower than this (same values).
    const ulong p0 = (ulong)M0 * ctr.x, p1 = (ulong)M1 * ctr.z;
    const uint hi0 = (uint)(p0 >> 32), lo0 = (uint)p0;
    const uint hi1 = (uint)(p1 >> 32), lo1 = (uint)p1;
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

// Eight consecutive blocks at once, lane j = block block0 + j: the same values as
// momp_random4(seed, step, op, block0 + j) in (x, y, z, w), computed in 8-wide vectors
// (about 2x faster per value on SIMD CPUs; used by kernels/noise.cl).
typedef struct {
  uint8 x, y, z, w;
} momp_philox8;

inline momp_philox8 momp_random4x8(const ulong seed, const ulong step, const uint op,
                                   const uint block0) {
  const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  momp_philox8 c;
  c.x = (uint8)(block0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
  c.y = (uint8)(op);
  c.z = (uint8)((uint)step);
  c.w = (uint8)((uint)(step >> 32));
  uint k0 = (uint)seed, k1 = (uint)(seed >> 32);
  for (int r = 0; r < 10; ++r) {
    const ulong8 p0 = convert_ulong8(c.x) * (ulong)M0, p1 = convert_ulong8(c.z) * (ulong)M1;
    momp_philox8 n;
    n.x = convert_uint8(p1 >> 32) ^ c.y ^ k0;
    n.y = convert_uint8(p1);
    n.z = convert_uint8(p0 >> 32) ^ c.w ^ k1;
    n.w = convert_uint8(p0);
    c = n;
    k0 += W0;
    k1 += W1;
  }
  return c;
}

// momp_uniform on 8 lanes: (0, 1].
inline float8 momp_uniform8(const uint8 bits) {
  return (convert_float8(bits >> 8) + 1.0f) * (1.0f / 16777216.0f);
}

#endif
