#include "experiments/train/task.hpp"

#include "layers/sign_translator.hpp"

namespace momp {

std::unique_ptr<TrainTask> make_train_task(Device& device, const ConfigNode& root, const TrainingConfig& cfg,
                                           const DataConfig& data) {
  if (is_translator(root.section("model"))) return make_translator_task(device, root, cfg, data);
  if (cfg.eval_metric != "dtw")
    root.section("training")
        .fail("eval_metric",
              "a pose model is selected by dtw (bleu4 is the back-translation "
              "evaluator's metric)");
  return make_pose_task(device, root, cfg, data);
}

}  // namespace momp
