// Expert analysis of a mixture of motion primitives (docs/evaluation.md; the MOMP paper's
// Figures 3 and 4 and its deactivation study): the gating weights alpha of gt-timed greedy
// decodes over a split, recorded per frame; per-expert usage, argmax share, mean max alpha and
// usage entropy; on synthetic corpora the agreement (NMI, purity) between each frame's argmax
// expert and the true primitive of that frame, beside the same figures for shuffled labels; and
// the deactivation study (each expert masked in turn: DTW-MJE change and any scores a caller's
// scorer gives the produced sequences, e.g. back-translation BLEU-4). Used by `momp test --experts`.
#pragma once
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/eval/pose_eval.hpp"

namespace momp {

// ---- label statistics (host only) ----

/// Shannon entropy in nats of the distribution proportional to `counts` (non-negative, not all
/// zero); zero counts contribute nothing.
double entropy_nats(const std::vector<double>& counts);

struct LabelAgreement {
  size_t frames = 0;                ///< labelled frames compared
  size_t clusters = 0;              ///< distinct cluster labels (experts used)
  size_t classes = 0;               ///< distinct class labels (primitives present)
  double mutual_information = 0.0;  ///< I(cluster; class) in nats
  double nmi = 0.0;                 ///< I / ((H(cluster) + H(class)) / 2); 1 when both have a single label
  double purity = 0.0;              ///< (1/N) sum over clusters of the count of its most frequent class
};

/// Agreement of two labellings of the same frames (any integer labels; equal sizes, at least
/// one frame). NMI uses the arithmetic mean of the two entropies (scikit-learn's default
/// normalized_mutual_info_score); purity is of the clusters with respect to the classes.
LabelAgreement label_agreement(const std::vector<int>& clusters, const std::vector<int>& classes);

// ---- alpha per decoded frame ----

/// The gating weights of a split's gt-timed decodes, one row per predicted frame.
struct AlphaFrames {
  size_t experts = 0;          ///< K
  size_t sequences = 0;        ///< decoded sequences
  std::vector<float> alpha;    ///< frames x K: sequence by sequence (split order), frame 1..N-1
  std::vector<int> primitive;  ///< per row, the true primitive of the ground-truth frame it
                               ///< produces (-1 rest and transitions); empty without .prims
  size_t frames() const { return experts == 0 ? 0 : alpha.size() / experts; }
};

/// K of the model's mixture, from a teacher-forced forward of the split's first sequence; an
/// Error saying so when the model has no mixture (its outputs carry no "alpha").
size_t mixture_experts(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc);

/// Greedy gt-timed decodes of enc's sequences (options.timing must be gt; first_n and
/// batch_size as evaluate_dtw) with alpha recorded at every step: decoder position t produces
/// frame t + 1 (docs/model.md, MOMP dataflow), so row t of a sequence pairs alpha_{t+1} with
/// the label of ground-truth frame t + 1; positions past a sequence's length are left out.
AlphaFrames record_alpha(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                         const PoseEvalOptions& options);

/// Per frame the expert with the largest alpha (the first of equal ones, as argmax mode).
std::vector<int> argmax_experts(const AlphaFrames& frames);

struct ExpertUsage {
  size_t frames = 0;
  std::vector<double> mean_alpha;          ///< per expert, the mean of alpha over the frames (sums to 1)
  std::vector<double> argmax_share;        ///< per expert, the share of frames where it has the top alpha
  double max_alpha_mean = 0.0;             ///< mean over frames of max_k alpha (1: one-hot, 1/K: uniform)
  double argmax_entropy = 0.0;             ///< entropy of argmax_share in nats
  double argmax_entropy_normalised = 0.0;  ///< argmax_entropy / log K (1: every expert as often)
};

ExpertUsage expert_usage(const AlphaFrames& frames);

struct PrimitiveAgreement {
  LabelAgreement actual;    ///< argmax expert against the true primitive, labelled frames only
  LabelAgreement shuffled;  ///< the same frames with the primitive labels permuted (chance)
  uint64_t seed = 0;        ///< of the permutation (HostRng + shuffle_with)
};

/// Frames labelled -1 (rest, transitions) are left out; needs frames.primitive and at least one
/// labelled frame.
PrimitiveAgreement primitive_agreement(const AlphaFrames& frames, uint64_t seed);

// ---- deactivation ----

/// Scores of produced sequences (each without its seed frame, with the reference's id, text and
/// gloss; PoseEvalResult::outputs), by name, e.g. {"BLEU-4", 12.3}.
using SequenceScorer = std::function<std::map<std::string, double>(const std::vector<Sequence>& produced)>;

struct DeactivatedExpert {
  int expert = 0;
  double dtw = 0.0;
  double dtw_change = 0.0;                      ///< dtw - the undeactivated dtw
  std::map<std::string, double> scores;         ///< the scorer's, when given
  std::map<std::string, double> score_changes;  ///< score - the undeactivated score
};

struct DeactivationStudy {
  double dtw = 0.0;                        ///< undeactivated decode
  std::map<std::string, double> scores;    ///< the scorer's on the undeactivated decode
  std::vector<DeactivatedExpert> experts;  ///< every expert not masked by `run` already
  double mean_dtw_change = 0.0;
  std::map<std::string, double> mean_score_changes;
  size_t sequences = 0;
};

/// Decodes enc (evaluate_dtw with `options`) once with `run` and once per expert k of the K
/// with k added to run.masked_experts (logit -inf); experts masked already are skipped. With a
/// scorer, each decode's produced sequences are handed to it.
DeactivationStudy deactivation_study(Device& device, Model& model, const MixtureRun& run, size_t num_experts,
                                     const EncodedSplit& enc, const PoseEvalOptions& options,
                                     const SequenceScorer& scorer = {});

// ---- the whole analysis, as `momp test --experts` runs it ----

struct ExpertAnalysisOptions {
  PoseEvalOptions eval;       ///< batch size, first_n; timing is gt
  uint64_t shuffle_seed = 1;  ///< of the shuffled-label baseline
  SequenceScorer scorer;      ///< optional, for the deactivation study
};

struct ExpertAnalysis {
  std::string split;
  size_t experts = 0;
  AlphaFrames frames;
  ExpertUsage usage;
  bool has_primitives = false;  ///< the split has .prims labels
  PrimitiveAgreement agreement;
  DeactivationStudy deactivation;
};

ExpertAnalysis analyse_experts(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                               const ExpertAnalysisOptions& options);

/// The analysis as JSON (docs/evaluation.md lists the keys; the per-frame alpha is left out).
nlohmann::json to_json(const ExpertAnalysis& analysis);

/// A short readable table: usage per expert, agreement beside chance, DTW change per expert.
std::string format_expert_table(const ExpertAnalysis& analysis);

}  // namespace momp
