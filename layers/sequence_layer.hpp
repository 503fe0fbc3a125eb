// The interface of layers that map a batch of sequences to a batch of sequences, and the
// context they share: lengths of the batch's sequences and, for decoders, the encoder memory.
#pragma once
#include "core/ag_ops.hpp"
#include "core/layer.hpp"

namespace momp {

struct SeqContext {
  Tensor lengths;         ///< int32 [B]: valid positions of x (the rest is padding)
  Var memory;             ///< encoder output [B, S, d] for cross-attention (decoders only)
  Tensor memory_lengths;  ///< int32 [B]: valid positions of memory
};

class SequenceLayer : public Layer {
 public:
  using Layer::Layer;
  /// x [B, T, C_in] -> [B, T, C_out].
  virtual Var forward(Tape& tape, const Var& x, const SeqContext& ctx) = 0;
};

}  // namespace momp
