// Deterministic reductions: every sum runs in a fixed order (no atomics, OpenCL 1.2 has no
// float atomics), so the same input gives the same bits on every run.
// Tunables: none; the host fixes the partial count.
#include "common.h"

// y[r] = sum (or mean) of x[r, 0..cols). One work-item per row, sequential in-row sum.
__kernel void reduce_last(const uint rows, const uint cols, const int mean, CTENSOR(float, x),
                          TENSOR(float, y)) {
  const uint r = get_global_id(0);
  if (r >= rows) return;
  __global const float* row = AT(x) + (ulong)r * cols;
  float acc = 0.0f;
  for (uint c = 0; c < cols; ++c) acc += row[c];
  AT(y)[r] = mean ? acc / (float)cols : acc;
}

// Stage 1 of a full reduction: partial[p] = sum of x[p*chunk .. min(n, (p+1)*chunk)).
__kernel void reduce_partials(const uint n, const uint chunk, CTENSOR(float, x),
                              TENSOR(float, partial), const uint parts) {
  const uint p = get_global_id(0);
  if (p >= parts) return;
  const uint begin = p * chunk;
  const uint end = min(n, begin + chunk);
  float acc = 0.0f;
  for (uint i = begin; i < end; ++i) acc += AT(x)[i];
  AT(partial)[p] = acc;
}

// Stage 2: y[0] = sum of the partials in order (a single work-item), divided by `divisor`.
__kernel void reduce_final(const uint parts, CTENSOR(float, partial), const float divisor,
                           TENSOR(float, y)) {
  if (get_global_id(0) != 0) return;
  float acc = 0.0f;
  for (uint p = 0; p < parts; ++p) acc += AT(partial)[p];
  AT(y)[0] = acc / divisor;
}
