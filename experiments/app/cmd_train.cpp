// `momp train CONFIG [--set key=value]... [--resume] [--overwrite] [--stop-at N]`: trains the
// config's model with its training: section into training.model_dir (docs/training.md).
// SIGINT / SIGTERM save a checkpoint and exit with 128 + the signal; --resume continues.
#include <memory>
#include <string>
#include <vector>

#include "experiments/app/command.hpp"
#include "experiments/train/trainer.hpp"

namespace momp {
namespace {

struct TrainArgs {
  std::string config;
  std::vector<std::string> overrides;
  bool resume = false, overwrite = false;
  long stop_at = 0;
};

std::function<int()> setup_train(CLI::App& sub) {
  auto a = std::make_shared<TrainArgs>();
  sub.add_option("config", a->config, "experiment YAML (data:, model:, training:)")->required();
  sub.add_option("--set", a->overrides,
                 "override a key: --set training.max_steps=2000 (value parsed as YAML)");
  sub.add_flag("--resume", a->resume, "continue the run in training.model_dir from its latest.ckpt");
  sub.add_flag("--overwrite", a->overwrite, "empty an existing run directory and start over");
  sub.add_option("--stop-at", a->stop_at, "stop after this many steps with a checkpoint (resume later)")
      ->check(CLI::PositiveNumber);
  return [a] {
    ConfigNode root = ConfigNode::load_file(a->config);
    for (const auto& o : a->overrides) root.apply_override(o);
    TrainOptions options;
    options.resume = a->resume;
    options.overwrite = a->overwrite;
    options.stop_at = (uint64_t)a->stop_at;
    Trainer trainer(*cli_device(false), root, options);
    return trainer.run().exit_code();
  };
}

MOMP_REGISTER(Command, "train", Command{40, "Train a model (stages, checkpoints, --resume)", setup_train});

}  // namespace
}  // namespace momp
