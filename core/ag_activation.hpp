// Differentiable pointwise activations (core/activation.hpp); the backward reads the input.
#pragma once
#include "core/activation.hpp"
#include "core/autograd.hpp"

namespace momp {

Var activation(Tape& tape, Activation a, const Var& x);
/// GELU, exact erf form by default; tanh_approximation selects torch's approximate="tanh".
inline Var gelu(Tape& tape, const Var& x, bool tanh_approximation = false) {
  return activation(tape, tanh_approximation ? Activation::gelu_tanh : Activation::gelu, x);
}
/// x / (1 + |x|), unscaled (SLT's spatial and text embeddings).
inline Var softsign(Tape& tape, const Var& x) { return activation(tape, Activation::softsign, x); }

}  // namespace momp
