// The test of a trained pose model behind `momp test` and `momp reproduce` (docs/evaluation.md):
// per split (dev, test) the mean-pose baseline, then per timing mode (gt, free) the DTW-MJE of
// greedy decodes and, with a back-translation evaluator, what it reads from them beside what
// it reads from the ground truth (the ceiling).
#pragma once
#include <cstdio>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/data/data_config.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/back_translation.hpp"
#include "layers/model.hpp"

namespace momp {

struct PoseTestOptions {
  size_t batch_size = 32;
  size_t max_train_frames = 1;      ///< L_max of the run: the free-timing threshold and length cap
  TrainedTranslator* bt = nullptr;  ///< the back-translation evaluator, or none
  bool ceiling = true;              ///< with bt: also its reading of the ground truth
  std::FILE* log = stdout;          ///< the table's lines; nullptr: quiet
};

/// Scores of every split and timing mode as JSON:
///   {dev: {mean_pose_dtw, sequences, bt_ground_truth?, gt: {dtw, frames, seconds, bt?}, free: ...},
///    test: ...}
/// Free-running decodes stop at the counter threshold or after max_train_frames frames (a
/// longer output than the longest training sequence cannot be a learned length).
nlohmann::json test_pose_model(Device& device, Model& model, const MixtureRun& run,
                               const RunVocabularies& vocabs, const DataConfig& data,
                               const PoseTestOptions& options);

}  // namespace momp
