// `momp test CONFIG [--ckpt FILE] [--set k=v]...`: DTW-MJE of the trained model (the run's
// best.ckpt unless --ckpt) on the dev and test splits in both timing modes (docs/design.md,
// Inference and evaluation), beside the mean-pose baseline, printed and written as
// <model_dir>/test_<checkpoint>.json. --require-ratio R exits 3 unless the dev DTW (gt timing)
// is at most R times the mean-pose baseline's. With `testing.bt_model` (a back-translation
// evaluator's run directory) the produced poses are also read back into text: BLEU-1..4,
// ROUGE-L and gloss WER beside the evaluator's score on the ground-truth poses (the ceiling);
// exit 4 when the dev ceiling's BLEU-4 is below testing.bt_bleu4_floor (default 10). For a
// back-translation config itself, its scores on the ground-truth dev and test poses.
// --experts adds the expert analysis of a mixture
// (experiments/eval/expert_analysis.hpp, docs/evaluation.md) on one split (--experts-split,
// default dev), printed and written as <model_dir>/experts_<checkpoint>.json.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/atomic_output.hpp"
#include "experiments/app/command.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/eval/back_translation.hpp"
#include "experiments/eval/expert_analysis.hpp"
#include "experiments/eval/pose_test.hpp"
#include "experiments/train/trained_model.hpp"

namespace momp {
namespace {

namespace fs = std::filesystem;

struct TestArgs {
  std::string config, ckpt;
  std::vector<std::string> overrides;
  size_t batch_size = 32;
  double require_ratio = 0.0;
  bool experts = false;
  std::string experts_split = "dev";
};

constexpr int kExitAboveRatio = 3;
constexpr int kExitBelowCeilingFloor = 4;

/// What the evaluator reads from `seqs` (at skip_frames `skip`), scored against `split`.
BackTranslationScores back_translate(Device& device, TrainedTranslator& bt, const std::vector<Sequence>& seqs,
                                     const Split& split, size_t skip) {
  return score_against(bt.read(device, sequence_pointers(seqs), skip), split);
}

/// `momp test` of a back-translation config: its scores on the ground-truth dev and test poses.
int run_test_translator(const TestArgs& a, const ConfigNode& root) {
  Device& device = *cli_device();
  const std::string run_dir = root.section("training").require<std::string>("model_dir");
  TrainedTranslator bt = load_trained_translator(device, run_dir, a.ckpt);
  const DataConfig data = DataConfig::from_config(root);
  nlohmann::json out;
  out["checkpoint"] = bt.checkpoint;
  out["config"] = a.config;
  std::printf("checkpoint %s\n", bt.checkpoint.c_str());
  for (const char* split_name : {"dev", "test"}) {
    const Split split = data.load(split_name);
    const BackTranslationScores s = back_translate(device, bt, split.sequences, split, data.skip_frames);
    out[split_name] = s.to_json();
    std::printf("%-5s ground truth  %s\n", split_name, s.line().c_str());
  }
  const std::string path =
      (fs::path(run_dir) / ("test_" + fs::path(bt.checkpoint).stem().string() + ".json")).string();
  write_file_atomic(path, out.dump(2) + "\n");
  std::printf("wrote %s\n", path.c_str());
  return 0;
}

int run_test(const TestArgs& a) {
  ConfigNode root = ConfigNode::load_file(a.config);
  for (const auto& o : a.overrides) root.apply_override(o);
  if (is_translator(root.section("model"))) return run_test_translator(a, root);
  const ConfigNode testing = root.child("testing");
  testing.check_keys({"bt_model", "bt_bleu4_floor"});
  const std::string bt_dir = testing.get<std::string>("bt_model", "");
  const double bt_floor = testing.get_weight("bt_bleu4_floor", 10.0);  // > 100 refuses every model
  Device& device = *cli_device();
  TrainedModel m = load_trained_model(device, root, a.ckpt);
  std::unique_ptr<TrainedTranslator> bt;
  if (!bt_dir.empty()) bt = std::make_unique<TrainedTranslator>(load_trained_translator(device, bt_dir));
  const DataConfig data = DataConfig::from_config(root);
  const MixtureRun run = m.built.model->default_run();
  const std::string ckpt_stem = fs::path(m.checkpoint).stem().string();
  std::unique_ptr<Split> experts_split;
  if (a.experts) {
    // Checked before the table: a model without a mixture fails here, not after the decodes.
    experts_split = std::make_unique<Split>(data.load(a.experts_split));
    mixture_experts(device, *m.built.model, run, encode_split(*experts_split, m.vocabs, data.src));
  }

  nlohmann::json out;
  out["checkpoint"] = m.checkpoint;
  out["step"] = m.state.value("step", 0);
  out["config"] = a.config;
  std::printf("checkpoint %s (step %llu)\n", m.checkpoint.c_str(),
              (unsigned long long)out["step"].get<uint64_t>());
  if (bt) {
    out["bt_model"] = bt->checkpoint;
    std::printf("back-translation evaluator %s (BLEU x 100 against the source sentences)\n",
                bt->checkpoint.c_str());
  }
  PoseTestOptions po;
  po.batch_size = a.batch_size;
  po.max_train_frames = m.max_train_frames;
  po.bt = bt.get();
  out.update(test_pose_model(device, *m.built.model, run, m.vocabs, data, po));
  const size_t skip = data.skip_frames;
  const std::string path = (fs::path(m.run_dir) / ("test_" + ckpt_stem + ".json")).string();
  write_file_atomic(path, out.dump(2) + "\n");
  std::printf("wrote %s\n", path.c_str());
  if (a.experts) {
    ExpertAnalysisOptions eo;
    eo.eval.batch_size = a.batch_size;
    if (bt)  // the deactivation study's BLEU-4 (the paper: about 0.83 lost per expert)
      eo.scorer = [&](const std::vector<Sequence>& produced) {
        const BackTranslationScores sc = back_translate(device, *bt, produced, *experts_split, skip);
        return std::map<std::string, double>{{"bleu4", sc.bleu[3]}, {"rouge_l", sc.rouge_l}};
      };
    const ExpertAnalysis analysis =
        analyse_experts(device, *m.built.model, run, encode_split(*experts_split, m.vocabs, data.src), eo);
    nlohmann::json ej = to_json(analysis);
    ej["checkpoint"] = m.checkpoint;
    ej["step"] = out["step"];
    ej["config"] = a.config;
    const std::string epath = (fs::path(m.run_dir) / ("experts_" + ckpt_stem + ".json")).string();
    write_file_atomic(epath, ej.dump(2) + "\n");
    std::printf("%swrote %s\n", format_expert_table(analysis).c_str(), epath.c_str());
  }
  // Both verdicts are printed; the exit status is the first that fails.
  int status = 0;
  if (bt) {
    const double ceiling = out["dev"]["bt_ground_truth"]["bleu4"].get<double>();
    if (ceiling < bt_floor) {
      std::fprintf(
          stderr,
          "momp test: the back-translation evaluator reads the ground-truth dev poses at BLEU-4 %.2f, "
          "below testing.bt_bleu4_floor %.2f: its scores of produced poses do not support a result "
          "(train it longer or on more data: %s)\n",
          ceiling, bt_floor, bt->run_dir.c_str());
      status = kExitBelowCeilingFloor;
    }
  }
  if (a.require_ratio > 0) {
    const double ratio = out["dev"]["gt"]["dtw"].get<double>() / out["dev"]["mean_pose_dtw"].get<double>();
    const bool ok = ratio <= a.require_ratio;
    std::printf("dev DTW (gt timing) / mean-pose baseline = %.3f, required <= %.3f: %s\n", ratio,
                a.require_ratio, ok ? "ok" : "FAILED");
    if (!ok && status == 0) status = kExitAboveRatio;
  }
  return status;
}

std::function<int()> setup_test(CLI::App& sub) {
  auto a = std::make_shared<TestArgs>();
  sub.add_option("config", a->config, "the experiment YAML the run was trained with")->required();
  sub.add_option("--ckpt", a->ckpt, "checkpoint (default: <training.model_dir>/best.ckpt)");
  sub.add_option("--set", a->overrides, "override a key (value parsed as YAML)");
  sub.add_option("--batch-size", a->batch_size, "sentences decoded together (default 32)")
      ->check(CLI::PositiveNumber);
  sub.add_option(
         "--require-ratio", a->require_ratio,
         "exit 3 unless dev DTW (gt timing) <= this x the mean-pose baseline's (the quickstart's check)")
      ->check(CLI::PositiveNumber);
  sub.add_flag("--experts", a->experts,
               "also analyse the mixture's experts (usage, agreement with .prims, deactivation) into "
               "experts_<checkpoint>.json");
  sub.add_option("--experts-split", a->experts_split, "the split --experts analyses (default dev)")
      ->check(CLI::IsMember({"train", "dev", "test"}));
  return [a] { return run_test(*a); };
}

MOMP_REGISTER(Command, "test",
              Command{50, "DTW-MJE of a trained model on dev and test (gt and free timing)", setup_test});

}  // namespace
}  // namespace momp
