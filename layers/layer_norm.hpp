// LayerNorm over the last dimension: gain 1 and bias 0 at init, eps 1e-6 (PT and SLT).
#pragma once
#include "core/ag_layer_norm.hpp"
#include "core/layer_norm.hpp"
#include "layers/sequence_layer.hpp"

namespace momp {

class LayerNorm : public SequenceLayer {
 public:
  struct Options {
    size_t dim = 0;
    float eps = kLayerNormEps;
    static Options from_yaml(const ConfigNode& node);
  };
  LayerNorm(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "layer_norm"; }
  std::string describe() const override { return std::to_string(options_.dim); }
  Var forward(Tape& tape, const Var& x, const SeqContext& ctx = {}) override;
  /// A pre-norm sublayer's input: forward(x), or, in a decoding step, the norm deferred to the
  /// products that read it (core/ag_layer_norm.hpp, pre_norm).
  PreNormed pre_norm(Tape& tape, const Var& x);

 private:
  Options options_;
  Param* gain_ = nullptr;
  Param* bias_ = nullptr;
};

}  // namespace momp
