#include "core/ag_attention.hpp"

#include "core/basic_ops.hpp"

namespace momp {

Var attention(Tape& tape, const Var& q, const Var& k, const Var& v, const AttentionOptions& opt) {
  Device& device = tape.device();
  AttentionDropout drop;
  if (tape.training() && opt.dropout > 0.0f) {
    drop.p = opt.dropout;
    drop.seed = tape.rng_seed();
    drop.step = tape.rng_step();
    drop.op = tape.next_rng_op();
  }
  MOMP_REQUIRE(q.value().rank() == 3, ShapeError,
               "attention: q has shape " << shape_str(q.shape()) << ", expected [B, Tq, H*dh]");
  const bool grad = tape.needs_grad({&q, &k, &v});
  MOMP_REQUIRE(!grad || opt.query_batch_stride == 0, ShapeError,
               "attention: a query sentence stride is inference-only (it has no backward)");
  Tensor out = Tensor::empty(device, q.shape());
  Tensor lse;
  if (grad) lse = Tensor::empty(device, {q.shape()[0], opt.heads, q.shape()[1]});
  attention_forward(q.value(), k.value(), v.value(), opt, drop, out, lse);
  Var result = make_output(tape, out, {&q, &k, &v});
  if (result.requires_grad())
    tape.record([q, k, v, result, lse, opt, drop] {
      float bq = 0, bk = 0, bv = 0;
      Tensor dq, dk, dv, dv_tmp;
      if (q.requires_grad()) dq = q.grad_target(bq);
      if (k.requires_grad()) dk = k.grad_target(bk);
      if (v.requires_grad()) {
        if (v.state() == k.state()) {
          // k and v are one Var: the kernel cannot write both into one buffer, so dv goes
          // through a temporary and is added after.
          dv_tmp = Tensor::empty(v.value().device(), v.shape());
        } else {
          dv = v.grad_target(bv);
        }
      }
      attention_backward(q.value(), k.value(), v.value(), result.value(), lse, result.grad(), opt, drop, dq,
                         bq, dk, bk, dv_tmp.defined() ? dv_tmp : dv, bv);
      if (dv_tmp.defined()) {
        Tensor g = v.grad_target(bv);
        axpby(1.0f, dv_tmp, bv, g);
      }
    });
  return result;
}

}  // namespace momp
