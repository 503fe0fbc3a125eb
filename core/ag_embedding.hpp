// Differentiable token embedding (core/embedding.hpp): gradient for the table only; the
// padding row gets none.
#pragma once
#include "core/autograd.hpp"
#include "core/embedding.hpp"

namespace momp {

/// table[ids] with shape ids.shape + [D]; padding_idx -1 means no padding row.
Var embedding(Tape& tape, const Tensor& ids, const Var& table, int padding_idx = -1);

}  // namespace momp
