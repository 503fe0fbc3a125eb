// Micro-kernels that measure the device's attainable peaks in the same run as a benchmark, so
// results can be stated as % of peak (dlprimitives `flops`). No tunables.
#include "common.h"

// 16 independent float16 FMA chains per work-item (enough to cover FMA latency on two ports),
// `iters` rounds: 16 * 16 * 2 * iters FLOPs per work-item. x stays in [b/(1-a)-ish] range, no
// denormals; the sum is stored so nothing is optimised away.
__kernel void fma_peak(const uint iters, const float a, const float b, TENSOR(float, out)) {
  const float16 va = (float16)(a), vb = (float16)(b);
  float16 x0 = (float16)(get_global_id(0) * 1e-6f);
  float16 x1 = x0 + 0.01f, x2 = x0 + 0.02f, x3 = x0 + 0.03f, x4 = x0 + 0.04f, x5 = x0 + 0.05f;
  float16 x6 = x0 + 0.06f, x7 = x0 + 0.07f, x8 = x0 + 0.08f, x9 = x0 + 0.09f, x10 = x0 + 0.10f;
  float16 x11 = x0 + 0.11f, x12 = x0 + 0.12f, x13 = x0 + 0.13f, x14 = x0 + 0.14f, x15 = x0 + 0.15f;
  for (uint i = 0; i < iters; ++i) {
    x0 = fma(x0, va, vb); x1 = fma(x1, va, vb); x2 = fma(x2, va, vb); x3 = fma(x3, va, vb);
    x4 = fma(x4, va, vb); x5 = fma(x5, va, vb); x6 = fma(x6, va, vb); x7 = fma(x7, va, vb);
    x8 = fma(x8, va, vb); x9 = fma(x9, va, vb); x10 = fma(x10, va, vb); x11 = fma(x11, va, vb);
    x12 = fma(x12, va, vb); x13 = fma(x13, va, vb); x14 = fma(x14, va, vb); x15 = fma(x15, va, vb);
  }
  float16 s = ((x0 + x1) + (x2 + x3)) + ((x4 + x5) + (x6 + x7)) + ((x8 + x9) + (x10 + x11)) +
              ((x12 + x13) + (x14 + x15));
  AT(out)[get_global_id(0)] = s.s0 + s.s1 + s.s2 + s.s3 + s.s4 + s.s5 + s.s6 + s.s7 + s.s8 +
                              s.s9 + s.sa + s.sb + s.sc + s.sd + s.se + s.sf;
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
