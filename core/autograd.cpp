#include "core/autograd.hpp"

#include "core/basic_ops.hpp"

namespace momp {

Var Var::constant(Tensor value) {
  auto s = std::make_shared<VarState>();
  s->value = std::move(value);
  return Var(s);
}

Var Var::with_grad(Tensor value) {
  auto s = std::make_shared<VarState>();
  s->value = std::move(value);
  s->requires_grad = true;
  return Var(s);
}

Tensor Var::grad_target(float& beta) const {
  VarState& s = *state_;
  MOMP_CHECK(s.requires_grad, "grad_target on a Var that needs no gradient");
  if (!s.grad.defined()) s.grad = Tensor::empty(s.value.device(), s.value.shape());
  beta = (s.grad_written || s.is_parameter) ? 1.0f : 0.0f;
  s.grad_written = true;
  return s.grad;
}

Tensor Var::grad_zeroed() const {
  VarState& s = *state_;
  MOMP_CHECK(s.requires_grad, "grad_zeroed on a Var that needs no gradient");
  if (!s.grad.defined()) s.grad = Tensor::empty(s.value.device(), s.value.shape());
  if (!s.grad_written && !s.is_parameter) s.grad.fill_zero();
  s.grad_written = true;
  return s.grad;
}

bool Tape::needs_grad(std::initializer_list<const Var*> inputs) const {
  if (!recording_) return false;
  for (const Var* v : inputs)
    if (v && v->requires_grad()) return true;
  return false;
}

void Tape::record(std::function<void()> backward) {
  MOMP_CHECK(recording_, "Tape::record while not recording");
  closures_.push_back(std::move(backward));
}

void Tape::backward(const Var& loss) {
  MOMP_REQUIRE(loss.value().numel() == 1, ShapeError,
               "backward: the loss must have one element, it has shape " << shape_str(loss.shape()));
  if (!loss.requires_grad()) return;  // nothing upstream needs a gradient
  float beta = 0;
  Tensor g = loss.grad_target(beta);
  g.fill(1.0f);  // on the device: no host round trip
  for (auto it = closures_.rbegin(); it != closures_.rend(); ++it) (*it)();
  closures_.clear();
}

Var make_output(Tape& tape, Tensor value, std::initializer_list<const Var*> inputs) {
  return tape.needs_grad(inputs) ? Var::with_grad(std::move(value)) : Var::constant(std::move(value));
}

Var make_identity_grad_output(Tape& tape, Tensor y, const Var& x) {
  Var out = make_output(tape, std::move(y), {&x});
  if (out.requires_grad())
    tape.record([x, out] {
      float beta;
      Tensor g = x.grad_target(beta);
      axpby(1.0f, out.grad(), beta, g);
    });
  return out;
}

}  // namespace momp
