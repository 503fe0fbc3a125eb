// DTW-MJE of a model's greedy decodes over a split (docs/model.md, DTW-MJE; docs/training.md,
// Validation), the mean-pose baseline it is judged against, and the mean start frame that
// free-running decodes start from. Used by the trainer's validation, `momp test` and the
// quickstart's check.
#pragma once
#include <string>
#include <vector>

#include "experiments/eval/greedy.hpp"
#include "experiments/eval/pose_batch.hpp"

namespace momp {

struct PoseEvalOptions {
  Timing timing = Timing::gt;
  size_t batch_size = 32;
  size_t first_n = 0;              ///< score only the first n sequences (file order); 0: all
  size_t max_output_length = 300;  ///< free timing: most predicted frames
  float stop_threshold = 1.0f;     ///< free timing: counter threshold (free_running_threshold)
  bool keep_outputs = false;       ///< fill PoseEvalResult::outputs
};

struct PoseEvalResult {
  double dtw = 0.0;               ///< mean DTW-MJE over the scored sequences
  size_t sequences = 0;           ///< scored
  size_t frames = 0;              ///< predicted frames (without the seed frames)
  double seconds = 0.0;           ///< wall time of decoding and scoring
  std::vector<Sequence> outputs;  ///< decodes without their seed frame (keep_outputs)
};

/// Greedy-decodes enc's sequences in batches (model in inference mode, cached StepModel) and
/// scores each against its reference frames 1..N-1.
PoseEvalResult evaluate_dtw(Device& device, Model& model, const MixtureRun& run, const EncodedSplit& enc,
                            const PoseEvalOptions& options, const Tensor& bos = {});

/// The mean over every frame of every sequence of `split` (151 values, counter included).
std::vector<float> mean_frame(const Split& split);
/// The mean first frame with counter 0: the start of decodes without a ground truth
/// (docs/model.md, Greedy decoding and stopping).
std::vector<float> mean_start_frame(const Split& split);

/// The mean-pose baseline's DTW-MJE: `mean` (151 values) repeated to each reference's length,
/// with the reference's own counters so both are truncated alike; first_n as above.
double mean_pose_dtw(const std::vector<float>& mean, const Split& split, size_t first_n = 0);

}  // namespace momp
