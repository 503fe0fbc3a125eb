#include "experiments/eval/pose_test.hpp"

#include <algorithm>

#include "experiments/eval/pose_eval.hpp"

namespace momp {

nlohmann::json test_pose_model(Device& device, Model& model, const MixtureRun& run,
                               const RunVocabularies& vocabs, const DataConfig& data,
                               const PoseTestOptions& options) {
  auto say = [&](const char* format, auto... args) {
    if (options.log) std::fprintf(options.log, format, args...);
  };
  TrainedTranslator* bt = options.bt;
  const size_t skip = data.skip_frames;
  const size_t max_frames = std::max<size_t>(options.max_train_frames, 1);
  const std::vector<float> mean = mean_frame(data.load("train"));
  nlohmann::json out;
  say("%-6s %-7s %10s %10s %8s %9s\n", "split", "timing", "DTW-MJE", "mean-pose", "ratio", "seconds");
  for (const char* split_name : {"dev", "test"}) {
    const Split split = data.load(split_name);
    const EncodedSplit enc = encode_split(split, vocabs, data.src);
    const double baseline = mean_pose_dtw(mean, split);
    nlohmann::json& js = out[split_name];
    js["mean_pose_dtw"] = baseline;
    js["sequences"] = split.sequences.size();
    if (bt && options.ceiling) {
      const BackTranslationScores ceiling =
          score_against(bt->read(device, sequence_pointers(split.sequences), skip), split);
      js["bt_ground_truth"] = ceiling.to_json();
      say("%-6s %-7s %s\n", split_name, "ground truth (ceiling)", ceiling.line().c_str());
    }
    for (Timing timing : {Timing::gt, Timing::free}) {
      PoseEvalOptions o;
      o.timing = timing;
      o.batch_size = options.batch_size;
      o.stop_threshold = free_running_threshold(max_frames);
      o.max_output_length = max_frames;
      o.keep_outputs = bt != nullptr;
      // Both modes start from the reference's first frame; free then runs on its own counter.
      const PoseEvalResult r = evaluate_dtw(device, model, run, enc, o);
      nlohmann::json& jt = js[timing_name(timing)];
      jt = {{"dtw", r.dtw}, {"frames", r.frames}, {"seconds", r.seconds}};
      say("%-6s %-7s %10.4f %10.4f %8.3f %9.2f\n", split_name, timing_name(timing), r.dtw, baseline,
          r.dtw / baseline, r.seconds);
      if (bt) {
        const BackTranslationScores s =
            score_against(bt->read(device, sequence_pointers(r.outputs), skip), split);
        jt["bt"] = s.to_json();
        say("%-6s %-7s %s\n", split_name, timing_name(timing), s.line().c_str());
      }
    }
  }
  return out;
}

}  // namespace momp
