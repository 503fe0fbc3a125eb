#include "core/ag_linear.hpp"

#include "core/basic_ops.hpp"
#include "core/gemm.hpp"

namespace momp {

Tensor linear_epilogue_backward(const Var& out, const Var& residual, bool relu, size_t rows, size_t cols) {
  Tensor dz = out.grad().view({rows, cols});
  if (relu) {
    Tensor masked = Tensor::empty(out.value().device(), {rows, cols});
    relu_backward(out.value().view({rows, cols}), dz, 0.0f, masked);
    dz = masked;
  }
  if (residual.defined() && residual.requires_grad()) {
    float beta;
    Tensor g = residual.grad_target(beta);
    axpby(1.0f, dz, beta, g.view({rows, cols}));
  }
  return dz;
}

QueryKeyValue self_attention_slab(Device& device, const Shape& shape) {
  const size_t n = shape_numel(shape);
  const Tensor slab = Tensor::zeros(device, {3 * n});
  return {Tensor(slab.storage(), slab.offset(), shape, DType::f32),
          Tensor(slab.storage(), slab.offset() + n, shape, DType::f32),
          Tensor(slab.storage(), slab.offset() + 2 * n, shape, DType::f32)};
}

StepQueries linear_qkv_into_slab(const PreNormed& input, const QueryKeyValue& w, const QueryKeyValue& bias,
                                 const QueryKeyValue& slab, size_t pos) {
  const Tensor& x = input.x.value();
  MOMP_REQUIRE(input.groups() == 1, ShapeError,
               "linear_qkv_into_slab: a pre-norm of " << input.groups() << " groups needs a grouped product");
  MOMP_REQUIRE(
      w.q.rank() == 2 && x.rank() == 3 && slab.q.rank() == 3 && x.dim(2) == w.q.dim(1) &&
          slab.q.dim(2) == w.q.dim(0) && slab.q.dim(0) == x.dim(0) && pos + x.dim(1) <= slab.q.dim(1),
      ShapeError,
      "linear_qkv_into_slab: x " << shape_str(x.shape()) << " w " << shape_str(w.q.shape()) << " into rows "
                                 << pos << ".. of a slab of " << shape_str(slab.q.shape()));
  const size_t B = x.dim(0), T = x.dim(1), in_f = w.q.dim(1), out_f = w.q.dim(0), L = slab.q.dim(1);
  MOMP_REQUIRE(bias.q.defined() == bias.k.defined() && bias.k.defined() == bias.v.defined(), ShapeError,
               "linear_qkv_into_slab: give all three biases or none");
  const GemmStack ws = gemm_stack({w.q, w.k, w.v}, 0, "linear_qkv_into_slab: weights");
  const GemmStack cs = gemm_stack({slab.q, slab.k, slab.v}, pos * out_f, "linear_qkv_into_slab: slab");
  GemmStack bs;
  if (bias.q.defined()) {
    check_shape("linear_qkv_into_slab", "bias", bias.q, {out_f});
    bs = gemm_stack({bias.q, bias.k, bias.v}, 0, "linear_qkv_into_slab: biases");
  }
  GemmSpec s;  // projection p (q, k, v), sentence b: x[b] [T, in] times w_p^T into slab_p[b, pos..]
  s.m = T, s.n = out_f, s.k = in_f, s.trans_b = true, s.batch_outer = 3, s.batch_inner = B;
  s.a = {in_f, 0, T * in_f};
  s.b = {in_f, ws.stride, 0};
  s.c = {out_f, cs.stride, L * out_f};
  s.bias = {0, bs.stride, 0};
  if (T == 1) {  // a decoding step: one matrix of B rows, L slab rows apart (not B one-row ones)
    s.m = B, s.batch_inner = 1;
    s.a.stride_inner = 0;
    s.c = {L * out_f, cs.stride, 0};
  }
  gemm_strided(s, x, ws.span, cs.span, bs.span, Tensor(), input.norm ? &*input.norm : nullptr);
  return {Tensor(slab.q.storage(), slab.q.offset() + pos * out_f, {B, T, out_f}, DType::f32), L * out_f};
}

Var linear(Tape& tape, const PreNormed& input, const Var& w, const Var* bias,
           const LinearEpilogue& epilogue) {
  const Var& x = input.x;
  MOMP_REQUIRE(input.groups() == 1, ShapeError,
               "linear: a pre-norm of " << input.groups() << " groups needs grouped_linear");
  MOMP_REQUIRE(
      w.defined() && w.value().rank() == 2, ShapeError,
      "linear: w has shape " << (w.defined() ? shape_str(w.shape()) : "[]") << ", expected [out, in]");
  const size_t out_f = w.shape()[0], in_f = w.shape()[1];
  MOMP_REQUIRE(x.value().rank() >= 1 && x.shape().back() == in_f, ShapeError,
               "linear: x has shape " << shape_str(x.shape()) << ", expected [..., " << in_f << "] for w "
                                      << shape_str(w.shape()));
  if (bias) check_shape("linear", "bias", bias->value(), {out_f});
  const size_t rows = x.value().numel() / in_f;
  Shape y_shape = x.shape();
  y_shape.back() = out_f;
  const Var* residual = epilogue.residual;
  if (residual) check_shape("linear", "residual", residual->value(), y_shape);

  Tensor y = Tensor::empty(tape.device(), y_shape);
  GemmSpec s;  // y = relu(residual + x w^T + b)
  s.m = rows, s.n = out_f, s.k = in_f, s.trans_b = true;
  s.a = {in_f, 0, 0};
  s.b = {in_f, 0, 0};
  s.c = s.r = {out_f, 0, 0};
  s.beta = residual ? 1.0f : 0.0f;
  s.relu = epilogue.relu;
  gemm_strided(s, x.value(), w.value(), y, bias ? bias->value() : Tensor(),
               residual ? residual->value() : Tensor(), input.norm ? &*input.norm : nullptr);
  if (input.norm) {
    MOMP_CHECK(!tape.recording(), "linear: a deferred pre-norm on a recording tape");
    return Var::constant(y);
  }

  Var b = bias ? *bias : Var();
  Var res = residual ? *residual : Var();
  const bool relu = epilogue.relu;
  Var out = make_output(tape, y, {&x, &w, bias, residual});
  if (out.requires_grad())
    tape.record([x, w, b, res, relu, out, rows, in_f, out_f] {
      Tensor dz = linear_epilogue_backward(out, res, relu, rows, out_f);
      float beta;
      if (x.requires_grad()) {
        Tensor dx = x.grad_target(beta);
        gemm(dz, w.value(), dx.view({rows, in_f}), false, false, 1.0f, beta);  // dz w
      }
      if (w.requires_grad()) {
        Tensor dw = w.grad_target(beta);
        gemm(dz, x.value().view({rows, in_f}), dw, true, false, 1.0f, beta);  // dz^T x
      }
      if (b.defined() && b.requires_grad()) {
        Tensor db = b.grad_target(beta);
        bias_grad(dz, db, beta);
      }
    });
  return out;
}

}  // namespace momp
