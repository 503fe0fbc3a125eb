// What one kind of training brings to the trainer's loop (experiments/train/trainer.cpp): its
// data, model and batches, a step's forward pass and loss terms, and its validation. Two kinds:
//   pose         every model of role `model` (PT, PT + MDN, MOMP, ...): text or gloss -> poses,
//                validated by DTW-MJE (experiments/train/pose_task.cpp)
//   translator   the back-translation evaluator (role `translator`): poses -> glosses and
//                text, validated by BLEU-4 (experiments/train/translator_task.cpp)
// The loop, the stages, the objective's weighting, the optimizer, the schedule, checkpoints
// and signals are the trainer's own and the same for both.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/atomic_output.hpp"
#include "core/checkpoint.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/train/objective.hpp"
#include "experiments/train/training_config.hpp"
#include "layers/model.hpp"

namespace momp {

/// One validation on the dev subset.
struct TaskValidation {
  double metric = 0;    ///< training.eval_metric
  nlohmann::json line;  ///< what validations.jsonl gets beside the trainer's own keys
  std::string summary;  ///< e.g. "dev DTW 7.5312 on 32 sequences"
};

class TrainTask {
 public:
  virtual ~TrainTask() = default;
  virtual ParamGroups& groups() = 0;
  /// The mixture run the stage plans start from (MixtureRun{} for a model without a mixture).
  virtual MixtureRun default_run() const = 0;
  /// Source lengths of the train sequences (PT's length-sorted batch pools).
  virtual std::vector<size_t> train_lengths() const = 0;
  /// The data line of the run log.
  virtual std::string data_summary() const = 0;
  /// A new run's files beside config.yaml (vocabularies, statistics).
  virtual void write_run_files(RunDir& dir) const = 0;
  /// State a checkpoint keeps beside parameters and moments, and its restore on resume.
  virtual std::vector<NamedTensor> checkpoint_tensors() const { return {}; }
  virtual void restore(const SafetensorsFile& /*file*/) {}
  /// Before the first step of every epoch (batches_per_epoch steps each).
  virtual void begin_epoch(uint64_t /*epoch*/, uint64_t /*batches_per_epoch*/) {}
  /// The forward pass of train sequences `indices` in the tape's mode with the plan's run:
  /// fills f.out and f.terms (unweighted; the objective weighs them). `epoch` is the step's
  /// epoch. Returns the frames the step learns from (the throughput line).
  virtual size_t forward(Tape& tape, const MixtureRun& run, const std::vector<size_t>& indices,
                         uint64_t epoch, StepForward& f) = 0;
  /// After the objective is formed, before backward (the pose task's noise statistics), with
  /// the outputs of the last forward.
  virtual void after_forward(const Outputs& /*out*/) {}
  /// Evaluates the first `sentences` dev sequences (0: all) in eval mode.
  virtual TaskValidation validate(size_t sentences, size_t batch_size) = 0;
  /// Whether a lower eval_metric is better (DTW) or a higher one (BLEU-4).
  virtual bool lower_is_better() const = 0;
  /// The module a parameter's gradient norm is reported under (docs/training.md, Loss scales).
  virtual std::string module_of(const std::string& param) const = 0;
};

/// The two kinds (pose_task.cpp, translator_task.cpp).
std::unique_ptr<TrainTask> make_pose_task(Device& device, const ConfigNode& root, const TrainingConfig& cfg,
                                          const DataConfig& data);
std::unique_ptr<TrainTask> make_translator_task(Device& device, const ConfigNode& root,
                                                const TrainingConfig& cfg, const DataConfig& data);

/// The task of `root`'s model: a translator model type gives the translator task, any other the
/// pose task. Loads the train and dev splits of `data` (absolute paths) and builds the model
/// with training.random_seed.
std::unique_ptr<TrainTask> make_train_task(Device& device, const ConfigNode& root, const TrainingConfig& cfg,
                                           const DataConfig& data);

}  // namespace momp
