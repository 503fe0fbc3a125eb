// The differentiable fused attention op: forward with kernels/attention.cl and, when the tape
// records and q, k or v needs a gradient, one closure running the two backward launches.
// Dropout on the attention weights is on only when the tape is in training mode and
// opt.dropout > 0; its Philox key is (tape.rng_seed(), tape.rng_step(), tape.next_rng_op()),
// and the backward regenerates the same mask from that key.
#pragma once
#include "core/attention.hpp"
#include "core/autograd.hpp"

namespace momp {

/// Multi-head attention of q [B, Tq, H*dh] over k, v [B, Tk, H*dh] (H = opt.heads); returns
/// [B, Tq, H*dh]. The lengths in opt are int32 [B] tensors (or undefined for none).
Var attention(Tape& tape, const Var& q, const Var& k, const Var& v, const AttentionOptions& opt);

}  // namespace momp
