#include "core/ag_activation.hpp"

namespace momp {

Var activation(Tape& tape, Activation a, const Var& x) {
  Tensor y = Tensor::empty(tape.device(), x.shape());
  activation(a, x.value(), y);
  Var out = make_output(tape, y, {&x});
  if (out.requires_grad())
    tape.record([a, x, out] {
      float beta;
      Tensor g = x.grad_target(beta);
      activation_backward(a, x.value(), out.grad(), beta, g);
    });
  return out;
}

}  // namespace momp
