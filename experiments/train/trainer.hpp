// The trainer behind `momp train` (docs/training.md): one loop for every model and stage. Each
// step the stage's plan (experiments/train/stage.hpp) freezes groups, picks the mixture's mode
// and epsilon and the loss terms; the objective sums the planned terms with their
// `training.loss_weights`; Adam steps the groups that trained. A step enqueues its work and
// never waits: losses, the NaN flag and the gradient norm are read once per logging_freq
// steps. Every validation_freq steps the dev subset is evaluated (DTW-MJE for a pose model,
// BLEU-4 for the back-translation evaluator: experiments/train/task.hpp), the plateau schedule
// steps, a checkpoint is saved and validations.jsonl gets a line.
#pragma once
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "core/config.hpp"
#include "core/device.hpp"

namespace momp {

struct TrainOptions {
  bool resume = false;      ///< continue from the run directory's latest.ckpt
  bool overwrite = false;   ///< empty an existing run directory first (else training.overwrite)
  uint64_t stop_at = 0;     ///< > 0: stop after this many steps with a checkpoint (resumable)
  std::FILE* log = stdout;  ///< progress lines and the run's report
};

struct TrainResult {
  uint64_t steps = 0;        ///< steps done
  std::string stop_reason;   ///< "max_steps", "learning_rate_min", "stop_at", "SIGINT", "SIGTERM"
  double best_metric = 0.0;  ///< the best validation eval_metric (DTW: the lowest; BLEU-4: the highest)
  uint64_t best_step = 0;
  double last_metric = 0.0;
  std::string run_dir;
  int exit_code() const;  ///< 0, or 128 + the signal for an interrupted run
};

/// A NaN or Inf in a loss term or the gradient norm: names the step and the term; the run's
/// last good checkpoint is kept.
class NonFiniteError : public Error {
 public:
  using Error::Error;
};

class Trainer {
 public:
  /// Reads `root` (sections data, model, training), loads the data, builds the model and opens
  /// the run directory (training.model_dir): refused when it holds a run unless resume or
  /// overwrite.
  Trainer(Device& device, const ConfigNode& root, const TrainOptions& options);
  ~Trainer();
  TrainResult run();

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace momp
