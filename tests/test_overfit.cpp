// The overfit check on real data (docs/training.md): MOMP trained with bcd on the 5 real
// PHOENIX14T training sequences of ../shared/data/phoenix14t_sample must reproduce them when
// decoded greedily with gt timing (not teacher forced, which nearly copies its input): DTW-MJE
// below half the mean-pose baseline's. PT's Gaussian noise is on: without it the decode drifts
// from what teacher forcing learnt (measured 0.59 of the baseline after 800 steps, 0.48 with
// noise, 0.39 with noise after the 1200 steps here). Label slow: it trains for about 30 s.
#include <unistd.h>

#include <filesystem>
#include <sstream>

#include "experiments/data/data_config.hpp"
#include "experiments/eval/pose_eval.hpp"
#include "experiments/train/trained_model.hpp"
#include "experiments/train/trainer.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"

using namespace momp;
using momp::test::test_device;
namespace fs = std::filesystem;

TEST_CASE("overfit: MOMP with bcd reproduces the 5 real sample sequences (gt-timed greedy decode)",
          "[slow]") {
  const std::string shared = momp::test::shared_data_dir();
  if (shared.empty() || !fs::exists(shared + "/phoenix14t_sample/train.skels")) {
    MOMP_SKIP("../shared/data/phoenix14t_sample is missing");
  }
  const fs::path run = fs::temp_directory_path() / ("momp-overfit-" + std::to_string(::getpid()));
  fs::remove_all(run);
  const std::string sample = shared + "/phoenix14t_sample/";
  std::ostringstream y;
  y << "data: {src: text, train: " << sample << "train, dev: " << sample << "dev, test: " << sample
    << "test}\n"
    << R"(model:
  type: momp
  gaussian_noise: true
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 64, ff_size: 128}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 64, ff_size: 128}
  pose_head:
    type: motion_primitives
    num_experts: 3
    expert: {hidden_size: 32, num_layers: 1, num_heads: 2, ff_size: 64}
    gating: {hidden_size: 32, num_layers: 1, num_heads: 2, ff_size: 64}
training:
  stage: {type: bcd}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  group_learning_rates: {gating: 0.0001}
  learning_rate: 0.003
  scheduling: none
  max_steps: 1200
  batch_size: 5
  validation_freq: 1200
  validation_sentences: 5
  diagnose_gradients: false
  model_dir: )"
    << run.string() << "\n";
  const ConfigNode root = ConfigNode::load_string(y.str(), "overfit.yaml");
  {
    TrainOptions o;
    o.log = nullptr;
    Trainer(test_device(), root, o).run();
  }
  TrainedModel m = load_trained_model(test_device(), root, (run / "latest.ckpt").string());
  const DataConfig data = DataConfig::from_config(root);
  const Split train = data.load("train");
  const EncodedSplit enc = encode_split(train, m.vocabs, "text");
  const PoseEvalResult r = evaluate_dtw(test_device(), *m.built.model, m.built.model->default_run(), enc, {});
  const double baseline = mean_pose_dtw(mean_frame(train), train);
  INFO("train DTW " << r.dtw << ", mean-pose baseline " << baseline);
  std::printf("overfit: train DTW-MJE %.4f (gt-timed greedy), mean-pose baseline %.4f, ratio %.3f\n", r.dtw,
              baseline, r.dtw / baseline);
  CHECK(r.sequences == 5);
  CHECK(r.dtw < 0.5 * baseline);
  fs::remove_all(run);
}
