// Token embedding lookup and its deterministic scatter-add backward (no atomics).
// Forward: y[n, :] = table[ids[n], :]; ids outside [0, vocab) give a zero row. Work-item
// (v, n) copies VW columns of token n.
// Backward: the work-item of (token n, column block b) does nothing unless n is the first
// occurrence of its id (a backward scan of ids[0..n), stopping at the first match); the first
// occurrence then owns that table row's column block and adds dy[m, block] for every m >= n
// with ids[m] == id, in increasing m. Each row block has exactly one writer and a fixed
// summation order, so the result is bit-identical on every run. Work is O(N^2 / 2) id
// compares plus O(N * D) adds; N = B * S tokens is ~1000 here, so the compares are cheap.
// The padding id and out-of-range ids get no gradient.
// Tunables: VW (vector width 4/8/16, default 8, vec.h); EMB_COLS (columns per backward
// work-item, a multiple of VW, default 256: one work-item per token for d = 256 was about 4x
// faster on PoCL than 64, since each block repeats the first-occurrence scan; a GPU may want
// smaller blocks for more parallelism).
#include "common.h"
#include "vec.h"

#ifndef EMB_COLS
#define EMB_COLS 256
#endif

__kernel void embedding_forward(const uint tokens, const uint vocab, const uint dim,
                                CTENSOR(int, ids), CTENSOR(float, table), TENSOR(float, y)) {
  const uint c = get_global_id(0) * VW, n = get_global_id(1);
  if (n >= tokens || c >= dim) return;
  const int id = AT(ids)[n];
  const bool ok = id >= 0 && (uint)id < vocab;
  __global const float* src = AT(table) + (ok ? (ulong)id * dim : 0);
  __global float* dst = AT(y) + (ulong)n * dim;
  if (c + VW <= dim) {
    vstoreV(ok ? vloadV(0, src + c) : (floatV)(0.0f), 0, dst + c);
  } else {
    for (uint k = c; k < dim; ++k) dst[k] = ok ? src[k] : 0.0f;
  }
}

// dtable[id, :] += sum over tokens m with ids[m] == id of dy[m, :] (the host has already
// scaled dtable by beta). Work-item (block, n).
__kernel void embedding_backward(const uint tokens, const uint vocab, const uint dim,
                                 const int padding_idx, CTENSOR(int, ids), CTENSOR(float, dy),
                                 TENSOR(float, dtable)) {
  const uint block = get_global_id(0), n = get_global_id(1);
  const uint begin = block * EMB_COLS;
  if (n >= tokens || begin >= dim) return;
  __global const int* id_list = AT(ids);
  const int id = id_list[n];
  if (id < 0 || (uint)id >= vocab || id == padding_idx) return;
  for (uint m = n; m-- > 0;)
    if (id_list[m] == id) return;  // an earlier token owns this row
  const uint end = min(dim, begin + EMB_COLS);
  const uint vend = begin + (end - begin) / VW * VW;
  __global float* row = AT(dtable) + (ulong)id * dim;
  for (uint m = n; m < tokens; ++m) {
    if (id_list[m] != id) continue;
    __global const float* g = AT(dy) + (ulong)m * dim;
    for (uint c = begin; c < vend; c += VW) vstoreV(vloadV(0, row + c) + vloadV(0, g + c), 0, row + c);
    for (uint c = vend; c < end; ++c) row[c] += g[c];
  }
}
