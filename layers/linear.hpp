// Linear: y = x W^T + b over the last dimension (PyTorch layout W [out, in]), Xavier-uniform
// weights and zero bias as PT initialises them.
#pragma once
#include "core/ag_linear.hpp"
#include "layers/sequence_layer.hpp"

namespace momp {

class Linear : public SequenceLayer {
 public:
  struct Options {
    size_t in = 0, out = 0;
    bool bias = true;
    static Options from_yaml(const ConfigNode& node);
  };
  Linear(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "linear"; }
  std::string describe() const override;
  Var forward(Tape& tape, const Var& x, const SeqContext& ctx = {}) override;
  /// forward with the GEMM's epilogue: relu(residual + x w^T + b), and a pre-norm input
  /// (core/ag_linear.hpp).
  Var forward(Tape& tape, const PreNormed& x, const LinearEpilogue& epilogue);
  const Param& weight() const { return *weight_; }
  const Param* bias() const { return bias_; }  ///< nullptr without one

 private:
  Options options_;
  Param* weight_ = nullptr;
  Param* bias_ = nullptr;
};

}  // namespace momp
