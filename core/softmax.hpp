// Softmax and log-softmax over the last dimension with an optional length mask, forward and
// backward (kernels/softmax.cl). Launchers check shapes (ShapeError), enqueue and never wait.
// Mask convention (docs/ops.md): x is seen as [rows, cols] with cols its last dimension; row r
// keeps the columns c < clamp(lengths[r / rows_per_length], 0, cols). For attention scores
// [B, H, Tq, Tk] with key lengths[B], rows_per_length = H * Tq. Excluded columns are written 0
// (by log_softmax too) and get gradient 0; a row with no kept column is all 0, never NaN.
#pragma once
#include "core/tensor.hpp"

namespace momp {

/// An optional int32 length mask over the last dimension; undefined lengths = no mask.
struct LengthMask {
  Tensor lengths;              ///< int32 [rows / rows_per_length]
  size_t rows_per_length = 1;  ///< consecutive rows that share one length
  bool defined() const { return lengths.defined(); }
};

/// y = softmax(x) over the last dimension.
void softmax(const Tensor& x, const Tensor& y, const LengthMask& mask = {});
/// y = log_softmax(x) over the last dimension.
void log_softmax(const Tensor& x, const Tensor& y, const LengthMask& mask = {});
/// dx = beta * dx + dL/dx from the softmax output y and dy = dL/dy.
void softmax_backward(const Tensor& y, const Tensor& dy, float beta, const Tensor& dx,
                      const LengthMask& mask = {});
/// dx = beta * dx + dL/dx from the log_softmax output y and dy = dL/dy.
void log_softmax_backward(const Tensor& y, const Tensor& dy, float beta, const Tensor& dx,
                          const LengthMask& mask = {});

}  // namespace momp
