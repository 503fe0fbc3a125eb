// The MOMP model (SPEC 5): the Progressive Transformer's translation network gives r, the
// decoder's final hidden state per frame; an optional CTC head Linear(d -> gloss vocab) on r
// carries the translation loss L_T; the mixture of motion primitives turns r into the output
// frames (SPEC 5.1: position t of r produces frame t+1). Parameters: translation, CTC head and
// experts in the build's group, the gating network in build.gating_group (its own learning
// rate, frozen in F steps).
#pragma once
#include "layers/motion_primitives.hpp"
#include "layers/progressive_transformer.hpp"

namespace momp {

struct MompOutput {
  Var r;           ///< [B, T, d] translation representation
  Var ctc_logits;  ///< [B, T, gloss vocab], undefined without a CTC head
  MixtureOutput mixture;  ///< y [B, T, 151], alpha, expert frames, choice
};

class MompModel : public Layer {
 public:
  static constexpr const char* kSummary = "Mixture of Motion Primitives (translation network + CTC head + mixture)";
  struct Options {
    ConfigNode model;  ///< the model: section (children read their own keys)
    bool ctc_head = true;
    static Options from_yaml(const ConfigNode& node);
  };
  MompModel(const Options& options, LayerBuild& build, const std::string& path);
  std::string type() const override { return "momp"; }
  MompOutput forward(Tape& tape, const ModelBatch& batch, const MixtureRun& run);
  TranslationNetwork& translation() { return *translation_; }
  MotionPrimitives& mixture() { return *mixture_; }
  bool has_ctc_head() const { return ctc_ != nullptr; }

 private:
  TranslationNetwork* translation_ = nullptr;
  Linear* ctc_ = nullptr;
  MotionPrimitives* mixture_ = nullptr;
};

}  // namespace momp
