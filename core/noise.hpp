// Random ops on the counter-based Philox RNG (kernels/noise.cl, kernels/philox.h): raw bits,
// inverted dropout and PT's per-feature Gaussian noise (docs/model.md, Gaussian noise
// augmentation), plus the noise's statistic (accumulate_feature_std). Every random value is a
// function of (seed, step, op, element index) only, so a step replays exactly on resume.
// Launchers check shapes (ShapeError), enqueue and never wait.
#pragma once
#include <cstdint>

#include "core/tensor.hpp"

namespace momp {

/// The RNG key of one random op: Tape::rng_seed(), rng_step() and next_rng_op().
struct RngKey {
  uint64_t seed = 0, step = 0;
  uint32_t op = 0;
};

/// out[i] = Philox value i of the key (int32 tensor holding the uint32 bits); the device side
/// of core/rng.hpp's random_at, for tests and host-side checks. one_block_path uses philox.h's
/// momp_random4 (one block per work-item) instead of the 8-wide momp_random4x8 the ops use.
void random_bits(const RngKey& key, const Tensor& out, bool one_block_path = false);

/// Inverted dropout: y = x / (1 - p) where the element's uniform u in (0, 1] exceeds p, else
/// 0. p in [0, 1]; p == 1 drops everything.
void dropout(const Tensor& x, float p, const RngKey& key, const Tensor& y);
/// dx = beta * dx + mask * dy / (1 - p), the mask regenerated from the same key (no storage).
void dropout_backward(const Tensor& dy, float p, const RngKey& key, float beta, const Tensor& dx);

/// y = x + rate * z * stds[c] over the last dimension C (stds [C]); z ~ N(0, 1) by Box-Muller on
/// the Philox uniforms; zero_last_feature sets z = 0 in column C - 1 (PT's counter). The
/// gradient is the identity (stds are detached statistics).
void add_feature_noise(const Tensor& x, const Tensor& stds, float rate, bool zero_last_feature,
                       const RngKey& key, const Tensor& y);

/// The statistic behind add_feature_noise's stds (docs/model.md, Gaussian noise augmentation):
/// acc[c] += sqrt(sum_n (e_nc - mean_c)^2 / (N - 1)), e = pred - target, the unbiased std of
/// feature c over all N rows (the product of the leading dimensions: B x T, padded rows
/// included, as PT's err is unmasked). pred and target are f32 [..., C] of one shape with
/// N >= 2, acc is f32 [C]. Call it once per training batch on zeroed acc and divide by the
/// batch count to get the next epoch's stds. One launch, two passes per column in a fixed
/// order (no atomics): the same bits on every run. ShapeError on mismatched shapes or N < 2.
void accumulate_feature_std(const Tensor& pred, const Tensor& target, const Tensor& acc);

}  // namespace momp
