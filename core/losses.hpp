// Losses as differentiable ops (kernels in kernels/losses.cl): token cross-entropy with an
// ignored padding index, and masked MSE / L1 on [B, T, C] with PT's normalisation (docs/model.md,
// Regression loss) or the alternatives. Every loss is a one-element device tensor: nothing is read
// back in a step. Reductions have a fixed order (deterministic bits). docs/optim.md explains the
// choices.
#pragma once
#include <string>

#include "core/autograd.hpp"

namespace momp {

// ---- cross-entropy ----

enum class CeReduction {
  sum,  ///< sum over non-ignored targets (SLT's translation loss, before its / batch)
  mean  ///< mean over non-ignored targets (PyTorch's default); 0 when every target is ignored
};

struct CrossEntropyOptions {
  int ignore_index = -100;  ///< targets equal to this contribute nothing (PyTorch's default)
  CeReduction reduction = CeReduction::mean;
  float scale = 1.0f;  ///< multiplies the loss and its gradient (a loss weight or 1 / B)
  /// e in [0, 1]: the target distribution is (1 - e) one-hot + e / V (PyTorch's
  /// CrossEntropyLoss(label_smoothing=e); SLT's translation loss option).
  float label_smoothing = 0.0f;
};

/// What the forward keeps for the backward: lse [N] per row and grad_scale [1] (d loss / d sum).
struct CrossEntropySaved {
  Tensor lse, grad_scale;
};

/// loss[0] = reduction over rows r with targets[r] != ignore_index of
/// -log softmax(logits[r])[targets[r]] (with label smoothing e: (1 - e) of it plus e times the
/// mean over v of -log softmax(logits[r])[v]), times scale. logits [N, V] f32, targets [N] i32, loss [1].
/// A target outside [0, V) that is not ignored makes the loss NaN (no host check: no sync).
CrossEntropySaved cross_entropy_forward(const Tensor& logits, const Tensor& targets,
                                        const CrossEntropyOptions& options, const Tensor& loss);
/// dlogits = beta * dlogits + dloss[0] * grad_scale * (softmax - onehot) on non-ignored rows
/// (0 on ignored ones). beta == 0 never reads dlogits.
void cross_entropy_backward(const Tensor& logits, const Tensor& targets, const CrossEntropySaved& saved,
                            const CrossEntropyOptions& options, const Tensor& dloss, float beta,
                            const Tensor& dlogits);

/// The differentiable op: a one-element Var; logits may be [..., V] with targets [...].
Var cross_entropy(Tape& tape, const Var& logits, const Tensor& targets,
                  const CrossEntropyOptions& options = {});

// ---- masked regression losses on [B, T, C] ----

enum class RegKind { mse, l1 };
enum class RegMask {
  nonzero,  ///< PT's RegLoss: element counts where target != 0
  lengths   ///< frame t of sequence b counts when t < lengths[b] (int32 [B])
};
/// With SSE = sum over valid elements of (pred - target)^2 (or |pred - target| for l1):
enum class RegNorm {
  pt,          ///< SSE / (B*T*C) / B: PT's mean over every element, then its / batch size
  valid_mean,  ///< SSE / (number of valid elements); 0 when none is valid
  frame_mean,  ///< SSE / (number of valid frames): per-frame squared error summed over C
  sum          ///< SSE
};

struct RegLossOptions {
  RegKind kind = RegKind::mse;
  RegMask mask = RegMask::nonzero;
  RegNorm normalisation = RegNorm::pt;
  float scale = 1.0f;  ///< multiplies the loss and its gradient (PT's loss_scale, lambda_A)
};

RegKind parse_reg_kind(const std::string& s);  ///< "mse" | "l1"; ConfigError otherwise
RegMask parse_reg_mask(const std::string& s);  ///< "nonzero" | "lengths"
RegNorm parse_reg_norm(const std::string& s);  ///< "pt" | "valid_mean" | "frame_mean" | "sum"
const char* name_of(RegKind k);
const char* name_of(RegMask m);
const char* name_of(RegNorm n);

/// What the forward keeps for the backward: grad_scale [1] = d loss / d SSE.
struct RegLossSaved {
  Tensor grad_scale;
};

/// loss[0] over pred, target [B, T, C] (lengths [B] i32 when options.mask is lengths).
RegLossSaved reg_loss_forward(const Tensor& pred, const Tensor& target, const Tensor& lengths,
                              const RegLossOptions& options, const Tensor& loss);
/// dpred = beta * dpred + dloss[0] * grad_scale * (2 (pred - target) | sign(pred - target)) on
/// valid elements, 0 elsewhere.
void reg_loss_backward(const Tensor& pred, const Tensor& target, const Tensor& lengths,
                       const RegLossSaved& saved, const RegLossOptions& options, const Tensor& dloss,
                       float beta, const Tensor& dpred);

/// The differentiable op (gradient for pred only; target and lengths are data).
Var reg_loss(Tape& tape, const Var& pred, const Tensor& target, const RegLossOptions& options = {},
             const Tensor& lengths = Tensor());

}  // namespace momp
