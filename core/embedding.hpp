// Token embedding lookup with a deterministic scatter-add backward (kernels/embedding.cl).
// Launchers check shapes (ShapeError), enqueue and never wait.
#pragma once
#include "core/tensor.hpp"

namespace momp {

/// y[..., :] = table[ids[...], :] for int32 ids of any shape; y has shape ids.shape + [D].
/// Ids outside [0, V) give a zero row. The padding row is looked up like any other (PT and
/// SLT zero it at initialisation and it never gets a gradient).
void embedding(const Tensor& ids, const Tensor& table, const Tensor& y);

/// dtable = beta * dtable + scatter-add of dy rows by id, in token order (deterministic, no
/// atomics). Tokens with id == padding_idx (-1: none) or outside [0, V) add nothing.
void embedding_backward(const Tensor& ids, const Tensor& dy, int padding_idx, float beta,
                        const Tensor& dtable);

}  // namespace momp
