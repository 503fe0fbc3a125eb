// Differentiable softmax and log-softmax over the last dimension with an optional length mask
// (core/softmax.hpp has the convention). The backward uses the saved output, not the input.
#pragma once
#include "core/autograd.hpp"
#include "core/softmax.hpp"

namespace momp {

Var softmax(Tape& tape, const Var& x, const LengthMask& mask = {});
Var log_softmax(Tape& tape, const Var& x, const LengthMask& mask = {});

}  // namespace momp
