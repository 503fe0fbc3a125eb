// `momp bench train`: the speed of a training step of the shipped models as the trainer runs
// it (experiments/train: the config's stage, objective, Adam, noise statistics), on random
// batches of a fixed shape. A timed run is one whole stage cycle (bcd: F, F, F, G), so the
// step time is the mean over whole cycles (docs/design.md, Training stages).
#pragma once
#include <string>
#include <vector>

#include "experiments/bench/bench_util.hpp"

namespace momp {

inline const std::vector<std::string> kDefaultTrainConfigs = {"configs/momp_t2p.yaml", "configs/pt_t2p.yaml"};

struct TrainBenchOptions {
  std::vector<std::string> configs;  ///< experiment YAMLs (model: and training:); empty: the defaults
  std::vector<std::string> sets;     ///< --set overrides applied to each config
  size_t batch = 32;                 ///< sentences per batch
  size_t frames = 100;               ///< frames per sentence (synth-phoenix's mean is about 100)
  size_t src_tokens = 20;            ///< source tokens per sentence (the last one </s>)
  size_t gloss_tokens = 10;          ///< CTC targets per sentence
  size_t src_vocab = 2892, gloss_vocab = 1089;  ///< PHOENIX14T train's sizes
  RunTiming run;
  std::string json_path;
  bool profile = false;  ///< after the timed runs, one stage cycle with per-launch device times
  /// A python with torch (a venv with the PyPI wheel): runs tests/peers/momp_torch.py
  /// bench-train on the same config and shape, with PoCL's thread count, and prints the ratio.
  std::string torch_python;
};

/// Prints one line per config: step time over whole cycles and per phase, frames/s, and the
/// launches and host syncs a step makes; with torch_python the peer's line and
/// `vs torch R` (R = momp's frames/s over the peer's). Returns the exit status.
int run_train_bench(const TrainBenchOptions& options, const DeviceOpener& open_device);

}  // namespace momp
