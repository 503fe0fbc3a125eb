// The `training:` section of an experiment config (docs/training.md lists every key). Key
// names follow Progressive Transformers / JoeyNMT where they have one (model_dir,
// validation_freq, keep_last_ckpts, batch_size, learning_rate, patience, eval_metric, ...).
// Every key is validated: an unknown key or a bad value is a ConfigError naming file:line:key.
#pragma once
#include <cstdint>
#include <map>
#include <string>

#include "core/config.hpp"
#include "core/losses.hpp"
#include "core/optim.hpp"

namespace momp {

struct TrainingConfig {
  ConfigNode stage;  ///< `stage:` ({type: joint | bcd | em, ...}); built by the stage registry
  std::string stage_type = "joint";
  /// Weight of each loss term by name (docs/layers.md, Loss terms); terms not listed weigh 1,
  /// a listed name no part of the model produces is an error (a typo never goes unnoticed).
  std::map<std::string, double> loss_weights;
  ConfigNode loss_weights_node;  ///< for errors naming file:line:key
  /// The regression terms: MSE over the valid frames (lengths), per-frame summed squared error
  /// averaged over frames (frame_mean: docs/training.md, Loss scales, says why not PT's).
  RegLossOptions regression{RegKind::mse, RegMask::lengths, RegNorm::frame_mean, 1.0f};

  AdamConfig adam;                                     ///< optimizer, betas, eps, weight decay, clipping
  std::map<std::string, double> group_learning_rates;  ///< per named group (else learning_rate)
  double learning_rate_min = 2e-4;                     ///< stop when the stop group's rate falls below
  std::string stop_group = "main";                     ///< the group the stop rule reads
  std::string scheduling = "plateau";                  ///< plateau | none
  int patience = 7;                                    ///< validations without improvement
  double decrease_factor = 0.7;
  double plateau_threshold = 1e-8;  ///< absolute improvement that counts (PyTorch's abs mode)

  uint64_t max_steps = 0;  ///< required
  size_t batch_size = 32;  ///< sentences per batch
  bool shuffle = true;
  uint64_t random_seed = 27;  ///< initialisation, batch order, dropout, noise, expert sampling

  uint64_t validation_freq = 1000;   ///< steps between validations (and checkpoints)
  size_t validation_sentences = 32;  ///< the first n dev sequences (0: all)
  std::string eval_metric = "dtw";   ///< model selection: dtw (lower is better) or bleu4 (higher)
  uint64_t logging_freq = 100;       ///< steps between progress lines (and loss reads)
  bool diagnose_gradients = true;    ///< per-term gradient norms at every validation

  std::string model_dir;  ///< the run directory (required)
  size_t keep_last_ckpts = 3;
  bool overwrite = false;

  static TrainingConfig from_node(const ConfigNode& training);
  static TrainingConfig from_config(const ConfigNode& root) { return from_node(root.section("training")); }

  /// The learning rate of group `name`.
  double learning_rate_of(const std::string& name) const;
  /// The loss weight of term `name`.
  double weight_of(const std::string& term) const;
};

}  // namespace momp
