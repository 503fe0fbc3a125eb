// The Linear op on Vars (PyTorch layout): y = x w^T + b with x [..., in], w [out, in], b [out].
// Forward and backward run on the GEMM of core/gemm.hpp; the bias gradient is its
// deterministic column reduction, so the whole op has fixed-order sums (same bits every run).
#pragma once
#include "core/autograd.hpp"

namespace momp {

/// y [..., out] = x w^T (+ bias). Backward (for whichever inputs need a gradient):
/// dx = dy w, dw += dy^T x, db += column sums of dy (over every leading index).
Var linear(Tape& tape, const Var& x, const Var& w, const Var* bias = nullptr);

}  // namespace momp
