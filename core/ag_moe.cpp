#include "core/ag_moe.hpp"

#include "core/basic_ops.hpp"
#include "core/gemm.hpp"

namespace momp {

namespace {

constexpr size_t kLocal = 64;
constexpr size_t kPerItem = 16;  // elements per work-item of the elementwise kernels (moe.cl)

size_t items(size_t n) { return (n + kPerItem - 1) / kPerItem; }

size_t last_dim(const Var& v) { return v.shape().empty() ? 0 : v.shape().back(); }

Shape with_last(Shape s, size_t last) {
  s.back() = last;
  return s;
}

}  // namespace

namespace {
// A deferred grouped pre-norm for a product batched over the G groups (batch_outer = g): gain
// and bias rows of group g at g * C.
const GemmLayerNorm* group_norm(const PreNormed& x, size_t G, size_t C, bool shared_input, const char* op,
                                GemmLayerNorm& out) {
  if (!x.norm) return nullptr;
  MOMP_REQUIRE(!shared_input && x.groups() == G, ShapeError,
               op << ": a pre-norm of " << x.groups() << " groups for " << G << " groups"
                  << (shared_input ? " with a shared input" : ""));
  out = *x.norm;
  out.stride_outer = C, out.stride_inner = 0;
  return &out;
}
}  // namespace

Var grouped_linear(Tape& tape, const PreNormed& input, const Var& w, const Var* bias, bool shared_input,
                   const LinearEpilogue& epilogue) {
  const Var& x = input.x;
  MOMP_REQUIRE(w.defined() && w.value().rank() == 3, ShapeError,
               "grouped_linear: w has shape " << (w.defined() ? shape_str(w.shape()) : "[]")
                                              << ", expected [groups, out, in]");
  const size_t G = w.shape()[0], out_f = w.shape()[1], in_f = w.shape()[2];
  const size_t x_cols = shared_input ? in_f : G * in_f;
  MOMP_REQUIRE(x.value().rank() >= 1 && last_dim(x) == x_cols, ShapeError,
               "grouped_linear: x has shape " << shape_str(x.shape()) << ", expected [..., " << x_cols
                                              << "] for w " << shape_str(w.shape()));
  if (bias) check_shape("grouped_linear", "bias", bias->value(), {G, out_f});
  const Shape y_shape = with_last(x.shape(), G * out_f);
  const Var* residual = epilogue.residual;
  if (residual) check_shape("grouped_linear", "residual", residual->value(), y_shape);
  const size_t rows = x.value().numel() / x_cols;
  Tensor y = Tensor::empty(tape.device(), y_shape);

  // Group g's matrices start at g * in (x; 0 for a shared input), g * out (y and the residual),
  // g * out * in (w); rows of x and y are strided by the whole group width. The residual and
  // the ReLU are the GEMM's epilogue: one launch for y = relu(residual + x_g w_g^T + b_g).
  GemmSpec fwd;
  fwd.m = rows, fwd.n = out_f, fwd.k = in_f, fwd.trans_b = true, fwd.batch_outer = G;
  fwd.a = {x_cols, shared_input ? 0 : in_f, 0};
  fwd.b = {in_f, out_f * in_f, 0};
  fwd.c = {G * out_f, out_f, 0};
  fwd.bias = {0, out_f, 0};
  fwd.r = fwd.c;
  fwd.beta = residual ? 1.0f : 0.0f;
  fwd.relu = epilogue.relu;
  if (shared_input) {
    // Every group reads the same x: one GEMM over the stacked [G * out, in] weight.
    fwd.n = G * out_f, fwd.batch_outer = 1;
    fwd.b = {in_f, 0, 0};
    fwd.c = fwd.r = {G * out_f, 0, 0};
    fwd.bias = {0, 0, 0};
  }
  GemmLayerNorm norm;
  const GemmLayerNorm* fused = group_norm(input, G, in_f, shared_input, "grouped_linear", norm);
  gemm_strided(fwd, x.value(), w.value(), y, bias ? bias->value() : Tensor(),
               residual ? residual->value() : Tensor(), fused);
  if (fused) {
    MOMP_CHECK(!tape.recording(), "grouped_linear: a deferred pre-norm on a recording tape");
    return Var::constant(y);
  }

  Var b = bias ? *bias : Var();
  Var res = residual ? *residual : Var();
  const bool relu = epilogue.relu;
  Var out = make_output(tape, y, {&x, &w, bias, residual});
  if (out.requires_grad())
    tape.record([x, w, b, res, relu, out, rows, x_cols, G, in_f, out_f, shared_input] {
      Tensor dz = linear_epilogue_backward(out, res, relu, rows, G * out_f);
      float beta;
      if (x.requires_grad()) {
        Tensor dx = x.grad_target(beta).view({rows, x_cols});
        if (shared_input) {
          gemm(dz, w.value().view({G * out_f, in_f}), dx, false, false, 1.0f, beta);  // sum_g dz_g w_g
        } else {
          GemmSpec s;
          s.m = rows, s.n = in_f, s.k = out_f, s.batch_outer = G, s.beta = beta;
          s.a = {G * out_f, out_f, 0};
          s.b = {in_f, out_f * in_f, 0};
          s.c = {G * in_f, in_f, 0};
          gemm_strided(s, dz, w.value(), dx);
        }
      }
      if (w.requires_grad()) {
        Tensor dw = w.grad_target(beta);
        if (shared_input) {
          gemm(dz, x.value().view({rows, in_f}), dw.view({G * out_f, in_f}), true, false, 1.0f, beta);
        } else {
          GemmSpec s;  // dw_g = dz_g^T x_g
          s.m = out_f, s.n = in_f, s.k = rows, s.trans_a = true, s.batch_outer = G, s.beta = beta;
          s.a = {G * out_f, out_f, 0};
          s.b = {G * in_f, in_f, 0};
          s.c = {in_f, out_f * in_f, 0};
          gemm_strided(s, dz, x.value().view({rows, x_cols}), dw);
        }
      }
      if (b.defined() && b.requires_grad()) {
        Tensor db = b.grad_target(beta);
        bias_grad(dz, db.view({G * out_f}), beta);
      }
    });
  return out;
}

StepQueries grouped_linear_qkv_into_slab(const PreNormed& input, const QueryKeyValue& w,
                                         const QueryKeyValue& bias, const QueryKeyValue& slab, size_t pos) {
  const Tensor& x = input.x.value();
  const char* op = "grouped_linear_qkv_into_slab";
  MOMP_REQUIRE(w.q.rank() == 3 && x.rank() == 3 && slab.q.rank() == 3, ShapeError,
               op << ": x " << shape_str(x.shape()) << ", w " << shape_str(w.q.shape()) << ", slab "
                  << shape_str(slab.q.shape()));
  const size_t G = w.q.dim(0), out_f = w.q.dim(1), in_f = w.q.dim(2);
  const size_t B = x.dim(0), T = x.dim(1), L = slab.q.dim(1);
  MOMP_REQUIRE(x.dim(2) == G * in_f && slab.q.dim(2) == G * out_f && slab.q.dim(0) == B && pos + T <= L,
               ShapeError,
               op << ": x " << shape_str(x.shape()) << " w " << shape_str(w.q.shape()) << " into rows " << pos
                  << ".. of a slab of " << shape_str(slab.q.shape()));
  check_shape(op, "bias", bias.q, {G, out_f});
  const size_t start = pos * G * out_f;
  const GemmStack ws = gemm_stack({w.q, w.k, w.v}, 0, std::string(op) + ": weights");
  const GemmStack bs = gemm_stack({bias.q, bias.k, bias.v}, 0, std::string(op) + ": biases");
  const GemmStack cs = gemm_stack({slab.q, slab.k, slab.v}, start, std::string(op) + ": slab");
  GemmLayerNorm norm;
  const GemmLayerNorm* fused = group_norm(input, G, in_f, false, op, norm);
  GemmSpec s;
  s.n = out_f, s.k = in_f, s.trans_b = true, s.batch_outer = G;
  if (T == 1) {
    // Batch (g, p): the B sentences are the rows of one matrix (slab rows L apart), not B
    // one-row matrices (PoCL pays per work-group: 20% of a batch-32 step); p picks the q, k or
    // v projection. The layer norm's gain is per group, the same for all three.
    s.m = B, s.batch_inner = 3;
    s.a = {G * in_f, in_f, 0};
    s.b = {in_f, out_f * in_f, ws.stride};
    s.c = {L * G * out_f, out_f, cs.stride};
    s.bias = {0, out_f, bs.stride};
    gemm_strided(s, x, ws.span, cs.span, bs.span, Tensor(), fused);
  } else {
    // Batch (g, b): x[b, :, g] [T, in] times w_g^T into slab_p[b, pos.., g], once per projection.
    s.m = T, s.batch_inner = B;
    s.a = {G * in_f, in_f, T * G * in_f};
    s.b = {in_f, out_f * in_f, 0};
    s.c = {G * out_f, out_f, L * G * out_f};
    s.bias = {0, out_f, 0};
    auto part = [](const QueryKeyValue& t, int p) -> const Tensor& {
      return p == 0 ? t.q : p == 1 ? t.k : t.v;
    };
    for (int p = 0; p < 3; ++p) {
      const Tensor& c = part(slab, p);
      gemm_strided(s, x, part(w, p), Tensor(c.storage(), c.offset() + start, {c.numel() - start}, DType::f32),
                   part(bias, p), Tensor(), fused);
    }
  }
  return {Tensor(slab.q.storage(), slab.q.offset() + start, {B, T, G * out_f}, DType::f32), L * G * out_f};
}

Var grouped_layer_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps) {
  MOMP_REQUIRE(gain.defined() && gain.value().rank() == 2, ShapeError,
               "grouped_layer_norm: gain has shape " << (gain.defined() ? shape_str(gain.shape()) : "[]")
                                                     << ", expected [groups, C]");
  const size_t G = gain.shape()[0], C = gain.shape()[1];
  check_shape("grouped_layer_norm", "bias", bias.value(), {G, C});
  MOMP_REQUIRE(x.value().rank() >= 1 && last_dim(x) == G * C, ShapeError,
               "grouped_layer_norm: x has shape " << shape_str(x.shape()) << ", expected [..., " << G * C
                                                  << "] for gain " << shape_str(gain.shape()));
  Device& d = tape.device();
  const size_t rows = x.value().numel() / (G * C), n = rows * G * C;
  // One launch: normalise and apply each group's affine; xhat (gain's gradient) only when a
  // backward will read it.
  const bool backward = tape.needs_grad({&x, &gain, &bias});
  Tensor mean = Tensor::empty(d, {rows * G}), rstd = Tensor::empty(d, {rows * G});
  Tensor y = Tensor::empty(d, x.shape());
  Tensor xhat = backward ? Tensor::empty(d, {rows * G, C}) : Tensor();
  layer_norm_grouped(x.value().view({rows * G, C}), gain.value(), bias.value(), eps, y.view({rows * G, C}),
                     mean, rstd, xhat);

  Var out = make_output(tape, y, {&x, &gain, &bias});
  if (out.requires_grad()) {
    Tensor ones = Tensor::empty(d, {C});
    ones.fill(1.0f);
    tape.record([x, gain, bias, out, ones, xhat, mean, rstd, rows, G, C, n] {
      Device& dev = out.value().device();
      Tensor dy = out.grad();
      float beta;
      if (gain.requires_grad()) {
        Tensor dg = gain.grad_target(beta);
        column_dot(dy.view({rows, G * C}), xhat.view({rows, G * C}), dg.view({G * C}), beta);
      }
      if (bias.requires_grad()) {
        Tensor db = bias.grad_target(beta);
        bias_grad(dy.view({rows, G * C}), db.view({G * C}), beta);
      }
      if (x.requires_grad()) {
        Tensor dxhat = Tensor::empty(dev, {rows * G, C});
        if (n)
          dev.kernel("moe", "affine_backward_x")
              .launch(items(n), kLocal, (unsigned)n, (unsigned)(G * C), dy, gain.value(), 0.0f, dxhat);
        LayerNormGrads g;
        g.dx = x.grad_target(g.beta_x).view({rows * G, C});
        layer_norm_backward(x.value().view({rows * G, C}), ones, mean, rstd, dxhat, g);
      }
    });
  }
  return out;
}

PreNormed grouped_pre_norm(Tape& tape, const Var& x, const Var& gain, const Var& bias, float eps) {
  MOMP_REQUIRE(gain.defined() && gain.value().rank() == 2, ShapeError,
               "grouped_pre_norm: gain has shape " << (gain.defined() ? shape_str(gain.shape()) : "[]")
                                                   << ", expected [groups, C]");
  const size_t G = gain.shape()[0], C = gain.shape()[1];
  const size_t rows = last_dim(x) ? x.value().numel() / last_dim(x) : 0;
  if (!defer_pre_norm(tape, rows, C)) return grouped_layer_norm(tape, x, gain, bias, eps);
  check_shape("grouped_pre_norm", "bias", bias.value(), {G, C});
  MOMP_REQUIRE(last_dim(x) == G * C, ShapeError,
               "grouped_pre_norm: x has shape " << shape_str(x.shape()) << ", expected [..., " << G * C
                                                << "] for gain " << shape_str(gain.shape()));
  MOMP_REQUIRE(eps >= 0, ShapeError, "grouped_pre_norm: eps " << eps << " is negative");
  return PreNormed(x, GemmLayerNorm{gain.value(), bias.value(), 0, 0, eps});
}

namespace {

// rows and K from alpha [..., K] and checks ye [..., K * F] against it.
size_t mixture_rows(const char* op, const Tensor& ye, const Tensor& alpha, size_t F, size_t& K) {
  MOMP_REQUIRE(alpha.rank() >= 1 && alpha.shape().back() > 0, ShapeError,
               op << ": alpha has shape " << shape_str(alpha.shape()));
  K = alpha.shape().back();
  check_shape(op, "experts", ye, with_last(alpha.shape(), K * F));
  return alpha.numel() / K;
}

}  // namespace

Var moe_blend(Tape& tape, const Var& ye, const Var& alpha, size_t F) {
  size_t K = 0;
  const size_t rows = mixture_rows("moe_blend", ye.value(), alpha.value(), F, K);
  Device& d = tape.device();
  Tensor y = Tensor::empty(d, with_last(alpha.shape(), F));
  if (rows > 0 && F > 0)
    d.kernel("moe", "blend_forward")
        .launch(items(rows * F), kLocal, (unsigned)rows, (unsigned)K, (unsigned)F, ye.value(), alpha.value(),
                y);
  Var out = make_output(tape, y, {&ye, &alpha});
  if (out.requires_grad())
    tape.record([ye, alpha, out, rows, K, F] {
      Device& dev = out.value().device();
      float beta;
      if (ye.requires_grad()) {
        Tensor dye = ye.grad_target(beta);
        dev.kernel("moe", "blend_backward_experts")
            .launch(items(rows * K * F), kLocal, (unsigned)rows, (unsigned)K, (unsigned)F, alpha.value(),
                    out.grad(), beta, dye);
      }
      if (alpha.requires_grad()) {
        Tensor da = alpha.grad_target(beta);
        dev.kernel("moe", "blend_backward_alpha")
            .launch(rows * K, kLocal, (unsigned)rows, (unsigned)K, (unsigned)F, ye.value(), out.grad(), beta,
                    da);
      }
    });
  return out;
}

Var moe_select(Tape& tape, const Var& ye, const Tensor& choice, size_t F) {
  MOMP_REQUIRE(choice.dtype() == DType::i32 && F > 0, ShapeError, "moe_select: choice must be int32");
  const size_t rows = choice.numel();
  MOMP_REQUIRE(
      rows > 0 && ye.value().numel() % (rows * F) == 0, ShapeError,
      "moe_select: experts " << shape_str(ye.shape()) << " do not fit " << rows << " frames of " << F);
  const size_t K = ye.value().numel() / (rows * F);
  Shape y_shape = choice.shape();
  y_shape.push_back(F);
  check_shape("moe_select", "experts", ye.value(), with_last(y_shape, K * F));
  Device& d = tape.device();
  Tensor y = Tensor::empty(d, y_shape);
  d.kernel("moe", "select_forward")
      .launch(items(rows * F), kLocal, (unsigned)rows, (unsigned)K, (unsigned)F, ye.value(), choice, y);
  Var out = make_output(tape, y, {&ye});
  if (out.requires_grad())
    tape.record([ye, choice, out, rows, K, F] {
      float beta;
      Tensor dye = ye.grad_target(beta);
      out.value()
          .device()
          .kernel("moe", "select_backward")
          .launch(items(rows * K * F), kLocal, (unsigned)rows, (unsigned)K, (unsigned)F, choice, out.grad(),
                  beta, dye);
    });
  return out;
}

namespace {

// Checks the optional int32 [K] mask of choose_expert and mix_uniform.
void check_mask(const char* op, const Tensor& masked, size_t K) {
  if (!masked.defined()) return;
  MOMP_REQUIRE(masked.dtype() == DType::i32, ShapeError, op << ": masked must be int32");
  check_shape(op, "masked", masked, {K});
}

}  // namespace

Tensor choose_expert(const Tensor& alpha, const Tensor& masked, float eps, bool argmax, const RngKey& key) {
  MOMP_REQUIRE(alpha.rank() >= 1 && alpha.shape().back() > 0, ShapeError,
               "choose_expert: alpha has shape " << shape_str(alpha.shape()));
  MOMP_REQUIRE(eps >= 0.0f && eps <= 1.0f, ShapeError,
               "choose_expert: eps = " << eps << " is outside [0, 1]");
  const size_t K = alpha.shape().back(), rows = alpha.numel() / K;
  check_mask("choose_expert", masked, K);
  Shape s = alpha.shape();
  s.pop_back();
  Tensor choice = Tensor::empty(alpha.device(), s, DType::i32);
  // Without a mask the kernel reads no mask element: alpha stands in as a valid buffer.
  const Tensor& mask_arg = masked.defined() ? masked : alpha;
  if (rows)
    alpha.device()
        .kernel("moe", "choose_expert")
        .launch(rows, kLocal, (unsigned)rows, (unsigned)K, alpha, eps, masked.defined() ? 1 : 0, mask_arg,
                argmax ? 1 : 0, key.seed, key.step, (unsigned)key.op, choice);
  return choice;
}

Var mix_uniform(Tape& tape, const Var& alpha, float eps, const Tensor& masked) {
  MOMP_REQUIRE(alpha.value().rank() >= 1 && last_dim(alpha) > 0, ShapeError,
               "mix_uniform: alpha has shape " << shape_str(alpha.shape()));
  MOMP_REQUIRE(eps >= 0.0f && eps <= 1.0f, ShapeError, "mix_uniform: eps = " << eps << " is outside [0, 1]");
  const size_t K = last_dim(alpha), n = alpha.value().numel();
  check_mask("mix_uniform", masked, K);
  Device& d = tape.device();
  Tensor y = Tensor::empty(d, alpha.shape());
  const int has_mask = masked.defined() ? 1 : 0;
  // Without a mask the kernels read no mask element: alpha stands in as a valid buffer (not y,
  // which the forward writes through a restrict pointer).
  const Tensor mask_arg = masked.defined() ? masked : alpha.value();
  if (n)
    d.kernel("moe", "mix_uniform_forward")
        .launch(items(n), kLocal, (unsigned)n, (unsigned)K, alpha.value(), eps, has_mask, mask_arg, y);
  Var out = make_output(tape, y, {&alpha});
  if (out.requires_grad())
    tape.record([alpha, out, eps, has_mask, mask_arg, n, K] {
      float beta;
      Tensor da = alpha.grad_target(beta);
      if (n)
        out.value()
            .device()
            .kernel("moe", "mix_uniform_backward")
            .launch(items(n), kLocal, (unsigned)n, (unsigned)K, out.grad(), eps, has_mask, mask_arg, beta,
                    da);
    });
  return out;
}

Var optional_output(Tape& tape, const Var& x) {
  if (!tape.needs_grad({&x})) return x;
  Var out = Var::with_grad(x.value());  // the same buffer, its own gradient
  tape.record([x, out] {
    if (!out.grad().defined()) {
      x.grad_zeroed();  // no loss read y: x's own backward then adds exact zeros
      return;
    }
    float beta;
    Tensor g = x.grad_target(beta);
    axpby(1.0f, out.grad(), beta, g);
  });
  return out;
}

Var mask_logits(Tape& tape, const Var& logits, const Tensor& masked) {
  const size_t K = last_dim(logits);
  check_shape("mask_logits", "masked", masked, {K});
  const size_t n = logits.value().numel();
  Tensor y = Tensor::empty(tape.device(), logits.shape());
  if (n)
    tape.device()
        .kernel("moe", "mask_logits")
        .launch(items(n), kLocal, (unsigned)n, (unsigned)K, logits.value(), masked, y);
  // The identity: the softmax after it already gives masked logits a zero gradient.
  return make_identity_grad_output(tape, y, logits);
}

Var alpha_losses(Tape& tape, const Var& alpha, const Tensor& lengths, bool literal) {
  MOMP_REQUIRE(alpha.value().rank() == 3, ShapeError,
               "alpha_losses: alpha has shape " << shape_str(alpha.shape()) << ", expected [B, T, K]");
  const size_t B = alpha.shape()[0], T = alpha.shape()[1], K = alpha.shape()[2];
  MOMP_REQUIRE(lengths.dtype() == DType::i32, ShapeError, "alpha_losses: lengths must be int32");
  check_shape("alpha_losses", "lengths", lengths, {B});
  Device& d = tape.device();
  Tensor out = Tensor::empty(d, {2}), stats = Tensor::empty(d, {K + 1});
  d.kernel("moe", "alpha_losses_forward")
      .launch(1, 1, (unsigned)B, (unsigned)T, (unsigned)K, alpha.value(), lengths, literal ? 1 : 0, out,
              stats);
  Var res = make_output(tape, out, {&alpha});
  if (res.requires_grad())
    tape.record([alpha, lengths, literal, res, stats, B, T, K] {
      float beta;
      Tensor da = alpha.grad_target(beta);
      res.value()
          .device()
          .kernel("moe", "alpha_losses_backward")
          .launch(B * T * K, kLocal, (unsigned)B, (unsigned)T, (unsigned)K, alpha.value(), lengths,
                  literal ? 1 : 0, stats, res.grad(), beta, da);
    });
  return res;
}

}  // namespace momp
