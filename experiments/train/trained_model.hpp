// A trained model from its run directory (docs/training.md, The run directory): the model the
// config's model: section describes, sized by the run's vocabulary files, with the weights of
// a checkpoint (best.ckpt unless one is named). `momp test` and `momp produce` start here.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/config.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "layers/model.hpp"

namespace momp {

struct TrainedModel {
  std::string run_dir, checkpoint;
  RunVocabularies vocabs;          ///< the run's src_vocab.txt, gloss_vocab.txt
  std::vector<float> start_frame;  ///< the run's start_frame.txt (151 values)
  size_t max_train_frames = 0;     ///< data_stats.json: L_max of the free-timing threshold
  BuiltModel built;
  nlohmann::json state;  ///< the checkpoint's training state (step, ...)
};

/// Loads from root's training.model_dir; `checkpoint` "" means <model_dir>/best.ckpt. A
/// missing file is an Error naming it and what writes it.
TrainedModel load_trained_model(Device& device, const ConfigNode& root, const std::string& checkpoint = "");

}  // namespace momp
