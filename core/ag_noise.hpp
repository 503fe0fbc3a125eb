// Differentiable random ops (core/noise.hpp), active only in training mode (Tape::training()).
// Each active call takes the key (tape.rng_seed(), tape.rng_step(), tape.next_rng_op()), so a
// forward pass replays exactly given the same Tape::set_rng(seed, step) and the same op order.
// An op index is taken whenever the tape is training, even for p == 0 or rate == 0, so the
// indices of later ops never depend on those values. Outside training both ops return x
// itself and take no index.
#pragma once
#include "core/autograd.hpp"
#include "core/noise.hpp"

namespace momp {

/// The key for the next random op of this forward pass.
inline RngKey next_rng_key(Tape& tape) {
  return RngKey{tape.rng_seed(), tape.rng_step(), tape.next_rng_op()};
}

/// Inverted dropout with drop probability p: x * mask / (1 - p). Backward regenerates the mask.
Var dropout(Tape& tape, const Var& x, float p);

/// True when dropout(tape, x, p) would return x itself (evaluation, or p = 0), for a caller that
/// then leaves the op out to fuse around it (a residual into the GEMM's epilogue). At p = 0 in
/// training it takes the key dropout would have taken, so later ops draw the same keys.
inline bool skip_identity_dropout(Tape& tape, float p) {
  if (!tape.training()) return true;
  if (p > 0.0f) return false;
  next_rng_key(tape);
  return true;
}

/// PT's Gaussian-noise augmentation (docs/model.md, Gaussian noise augmentation):
/// x + rate * z * stds per feature (last dimension), z ~ N(0, 1), z = 0 in the last feature when
/// zero_last_feature (the counter). Gradient: the identity for x; stds is a detached statistic.
Var add_feature_noise(Tape& tape, const Var& x, const Tensor& stds, float rate,
                      bool zero_last_feature = true);

}  // namespace momp
