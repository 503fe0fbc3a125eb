// Differentiable ops on Vars: each computes its forward with kernels and, when the tape
// records and an input needs a gradient, records one closure with its backward kernels.
// This file holds the basic ones; each further op family adds its own header/source pair in
// core/ (ag_<family>.hpp) following the same pattern.
#pragma once
#include <vector>

#include "core/autograd.hpp"

namespace momp {

Var add(Tape& tape, const Var& a, const Var& b);
Var mul(Tape& tape, const Var& a, const Var& b);
Var scale(Tape& tape, const Var& x, float s);
Var relu(Tape& tape, const Var& x);
/// Sum (mean) of every element: a one-element Var, the usual last op before backward().
Var sum_all(Tape& tape, const Var& x, bool mean = false);
/// x[..., begin:end, ...] along dim.
Var slice(Tape& tape, const Var& x, size_t dim, size_t begin, size_t end);
/// Concatenation along dim.
Var concat(Tape& tape, const std::vector<Var>& xs, size_t dim);

}  // namespace momp
