// Micro-kernels that measure the device's attainable peaks in the same run as a benchmark, so
// results can be stated as % of peak (dlprimitives `flops`). fma_peak takes VW (vec.h) and
// PEAK_CHAINS from the device; the bandwidth kernels have no tunables.
#include "common.h"
#include "vec.h"

// FMA throughput: PEAK_CHAINS independent chains of floatV (VW: the device's native float
// width, set by experiments/bench/peak.cpp) per work-item, `iters` rounds: PEAK_CHAINS * VW * 2 *
// iters FLOPs per work-item. The chains must fit the register file with room for a and b: 16
// float16 chains are 32 registers on AVX2 (16 ymm), which spill and read about 40% of that
// peak; 12 float8 chains fit and cover FMA latency on two ports. x stays in a small range (no
// denormals); the sum is stored so nothing is optimised away.
#ifndef PEAK_CHAINS
#define PEAK_CHAINS 12  // with vec.h's default VW 8
#endif
__kernel void fma_peak(const uint iters, const float a, const float b, TENSOR(float, out)) {
  const floatV va = (floatV)(a), vb = (floatV)(b);
  floatV x0 = (floatV)(get_global_id(0) * 1e-6f);
  floatV x1 = x0 + 0.01f, x2 = x0 + 0.02f, x3 = x0 + 0.03f, x4 = x0 + 0.04f, x5 = x0 + 0.05f;
  floatV x6 = x0 + 0.06f, x7 = x0 + 0.07f, x8 = x0 + 0.08f, x9 = x0 + 0.09f, x10 = x0 + 0.10f;
  floatV x11 = x0 + 0.11f;
#if PEAK_CHAINS == 16
  floatV x12 = x0 + 0.12f, x13 = x0 + 0.13f, x14 = x0 + 0.14f, x15 = x0 + 0.15f;
#elif PEAK_CHAINS != 12
#error "PEAK_CHAINS must be 12 or 16"
#endif
  for (uint i = 0; i < iters; ++i) {
    x0 = fma(x0, va, vb); x1 = fma(x1, va, vb); x2 = fma(x2, va, vb); x3 = fma(x3, va, vb);
    x4 = fma(x4, va, vb); x5 = fma(x5, va, vb); x6 = fma(x6, va, vb); x7 = fma(x7, va, vb);
    x8 = fma(x8, va, vb); x9 = fma(x9, va, vb); x10 = fma(x10, va, vb); x11 = fma(x11, va, vb);
#if PEAK_CHAINS == 16
    x12 = fma(x12, va, vb); x13 = fma(x13, va, vb); x14 = fma(x14, va, vb); x15 = fma(x15, va, vb);
#endif
  }
  floatV s = ((x0 + x1) + (x2 + x3)) + ((x4 + x5) + (x6 + x7)) + ((x8 + x9) + (x10 + x11));
#if PEAK_CHAINS == 16
  s += (x12 + x13) + (x14 + x15);
#endif
  AT(out)[get_global_id(0)] = hsumV(s);
}

// y = x over n16 float16 values, each work-item copying `chunk` consecutive vectors (streaming
// per thread). Moves 2 * 64 * n16 bytes.
__kernel void copy_peak(const uint n16, const uint chunk, CTENSOR(float, x), TENSOR(float, y)) {
  const uint begin = get_global_id(0) * chunk;
  const uint end = min(n16, begin + chunk);
  for (uint i = begin; i < end; ++i) vstore16(vload16(i, AT(x)), i, AT(y));
}

// out[item] = the sum of `chunk` consecutive float16 vectors of x (streaming reads per thread,
// one float written per work-item). Reads 64 * n16 bytes: the bound of a pass that only reads,
// such as a decoding step reading its weights.
__kernel void read_peak(const uint n16, const uint chunk, CTENSOR(float, x), TENSOR(float, out)) {
  const uint begin = get_global_id(0) * chunk;
  const uint end = min(n16, begin + chunk);
  float16 acc = (float16)(0.0f);
  for (uint i = begin; i < end; ++i) acc += vload16(i, AT(x));
  if (begin < n16)
    AT(out)[get_global_id(0)] = ((acc.s0 + acc.s1) + (acc.s2 + acc.s3)) + ((acc.s4 + acc.s5) + (acc.s6 + acc.s7)) +
                                ((acc.s8 + acc.s9) + (acc.sa + acc.sb)) + ((acc.sc + acc.sd) + (acc.se + acc.sf));
}
