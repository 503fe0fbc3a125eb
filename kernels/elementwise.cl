// Elementwise ops over n values; one work-item per element, bounds-checked tail.
// No tunables: the host launches 1-D groups of a fixed size.
#include "common.h"

__kernel void add(const uint n, CTENSOR(float, a), CTENSOR(float, b), TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < n) AT(y)[i] = AT(a)[i] + AT(b)[i];
}

__kernel void mul(const uint n, CTENSOR(float, a), CTENSOR(float, b), TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < n) AT(y)[i] = AT(a)[i] * AT(b)[i];
}

// y = alpha * x + beta * y (beta == 0 never reads y, so y may be uninitialised).
__kernel void axpby(const uint n, const float alpha, CTENSOR(float, x), const float beta,
                    TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < n) AT(y)[i] = beta == 0.0f ? alpha * AT(x)[i] : alpha * AT(x)[i] + beta * AT(y)[i];
}

__kernel void relu(const uint n, CTENSOR(float, x), TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < n) AT(y)[i] = fmax(AT(x)[i], 0.0f);
}

// dx = dy where x > 0 (the subgradient at 0 is 0), accumulated: dx = beta * dx + g.
__kernel void relu_backward(const uint n, CTENSOR(float, x), CTENSOR(float, dy), const float beta,
                            TENSOR(float, dx)) {
  const uint i = get_global_id(0);
  if (i < n) {
    const float g = AT(x)[i] > 0.0f ? AT(dy)[i] : 0.0f;
    AT(dx)[i] = beta == 0.0f ? g : beta * AT(dx)[i] + g;
  }
}

// y[r, c] = x[r, c] + bias[c] over rows x cols.
__kernel void bias_add(const uint rows, const uint cols, CTENSOR(float, x), CTENSOR(float, bias),
                       TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < rows * cols) AT(y)[i] = AT(x)[i] + AT(bias)[i % cols];
}

// 2-D strided block copy: dst[r * dst_stride + c] = src[r * src_stride + c] for r < rows,
// c < cols. Slices, concatenation and their backward passes are all this one kernel.
__kernel void copy_block(const uint rows, const uint cols, CTENSOR(float, src),
                         const uint src_stride, TENSOR(float, dst), const uint dst_stride) {
  const uint c = get_global_id(0), r = get_global_id(1);
  if (c < cols && r < rows) AT(dst)[(ulong)r * dst_stride + c] = AT(src)[(ulong)r * src_stride + c];
}

// y = beta * y + factor * s[0] for n elements: the backward of a full sum or mean, whose
// upstream gradient s is a one-element tensor that stays on the device.
__kernel void broadcast_scalar(const uint n, CTENSOR(float, s), const float factor,
                               const float beta, TENSOR(float, y)) {
  const uint i = get_global_id(0);
  if (i < n) {
    const float g = factor * AT(s)[0];
    AT(y)[i] = beta == 0.0f ? g : beta * AT(y)[i] + g;
  }
}
