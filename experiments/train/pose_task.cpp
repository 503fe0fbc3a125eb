// The pose task of the trainer (experiments/train/task.hpp): every `model:` of role model
// (PT, PT + MDN, MOMP and its variants). Batches are PT's (experiments/eval/pose_batch.hpp);
// PT's Gaussian noise scale comes from the last epoch's per-feature error statistics; the dev
// metric is DTW-MJE of greedy decodes in gt timing, and validations.jsonl also gets the
// teacher-forced dev losses and the mixture's expert usage.
#include <algorithm>

#include "core/basic_ops.hpp"
#include "core/noise.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/expert_analysis.hpp"
#include "experiments/eval/pose_eval.hpp"
#include "experiments/train/task.hpp"

namespace momp {

namespace {

class PoseTask : public TrainTask {
 public:
  PoseTask(Device& device, const ConfigNode& root, const TrainingConfig& cfg, const DataConfig& data)
      : d_(device), regression_(cfg.regression), src_(data.src) {
    train_ = data.load("train");
    dev_ = data.load("dev");
    vocabs_ = load_run_vocabularies(data, train_);
    train_enc_ = encode_split(train_, vocabs_, data.src);
    dev_enc_ = encode_split(dev_, vocabs_, data.src);
    start_frame_ = mean_start_frame(train_);
    const ConfigNode model = root.section("model");
    noise_on_ = model.get<bool>("gaussian_noise", false);
    // Refused here, before any device allocation, when the memory estimate exceeds the device's.
    built_ = build_model(
        model,
        {vocabs_.source.size(), vocabs_.gloss.size(), kFrameValues, cfg.batch_size, train_.max_frames()},
        &device, cfg.random_seed);
    noise_acc_ = Tensor::zeros(device, {(size_t)kFrameValues});
    noise_stds_ = Tensor::zeros(device, {(size_t)kFrameValues});
  }

  ParamGroups& groups() override { return *built_.groups; }
  MixtureRun default_run() const override { return built_.model->default_run(); }
  std::vector<size_t> train_lengths() const override {
    std::vector<size_t> out;
    for (const auto& ids : train_enc_.src) out.push_back(ids.size());
    return out;
  }
  std::string data_summary() const override {
    return "train " + std::to_string(train_.sequences.size()) + ", dev " +
           std::to_string(dev_.sequences.size()) + " sequences; vocabularies source " +
           std::to_string(vocabs_.source.size()) + ", gloss " + std::to_string(vocabs_.gloss.size()) + " (" +
           vocabs_.origin + ")";
  }
  void write_run_files(RunDir& dir) const override {
    vocabs_.source.save(dir.file("src_vocab.txt"));
    vocabs_.gloss.save(dir.file("gloss_vocab.txt"));
    std::ostringstream frame;
    frame.precision(9);
    for (size_t i = 0; i < start_frame_.size(); ++i) frame << (i ? " " : "") << start_frame_[i];
    dir.write_file("start_frame.txt", frame.str() + "\n");
    const size_t max_frames = train_.max_frames();
    nlohmann::json stats = {
        {"train_sequences", train_.sequences.size()}, {"max_train_frames", max_frames}, {"src", src_}};
    dir.write_file("data_stats.json", stats.dump(2) + "\n");
  }
  std::vector<NamedTensor> checkpoint_tensors() const override {
    return {{"train.noise_acc", noise_acc_.shape(), noise_acc_.to_host()},
            {"train.noise_stds", noise_stds_.shape(), noise_stds_.to_host()}};
  }
  void restore(const SafetensorsFile& file) override {
    noise_acc_.copy_from_host(file.read("train.noise_acc"));
    noise_stds_.copy_from_host(file.read("train.noise_stds"));
  }
  void begin_epoch(uint64_t epoch, uint64_t batches_per_epoch) override {
    if (!noise_on_ || epoch == 0) return;
    // Last epoch's mean of the per-batch stds becomes the noise scale.
    axpby(1.0f / (float)batches_per_epoch, noise_acc_, 0.0f, noise_stds_);
    noise_acc_.fill_zero();
  }
  size_t forward(Tape& tape, const MixtureRun& run, const std::vector<size_t>& indices, uint64_t epoch,
                 StepForward& f) override {
    batch_ = upload_batch(d_, train_enc_, indices);
    if (noise_on_ && epoch > 0) batch_.model.noise_stds = noise_stds_;  // none in the first epoch
    f.out = built_.model->forward(tape, batch_.model, run);
    LossTargets targets = batch_.targets;
    targets.regression = regression_;
    f.terms = built_.model->losses(tape, f.out, targets);
    return batch_.frames;
  }
  void after_forward(const Outputs& out) override {
    if (noise_on_) accumulate_feature_std(out.get("frames").value(), batch_.targets.frames, noise_acc_);
  }
  TaskValidation validate(size_t sentences, size_t batch_size) override;
  bool lower_is_better() const override { return true; }
  std::string module_of(const std::string& param) const override {
    if (param.rfind("pose_head.", 0) == 0) {
      const size_t dot = param.find('.', 10);
      return dot == std::string::npos ? "pose_head" : param.substr(0, dot);
    }
    if (param.rfind("aux_head.", 0) == 0) return "aux_head";
    return "translation";
  }

 private:
  Device& d_;
  RegLossOptions regression_;  ///< training.regression: the pose heads' regression terms
  std::string src_;            ///< data.src
  Split train_, dev_;
  RunVocabularies vocabs_;
  EncodedSplit train_enc_, dev_enc_;
  std::vector<float> start_frame_;
  BuiltModel built_;
  bool noise_on_ = false;
  Tensor noise_acc_, noise_stds_;  ///< [F]: this epoch's summed batch stds; last epoch's mean
  DeviceBatch batch_;              ///< the last forward's batch (the noise statistics read it)
};

TaskValidation PoseTask::validate(size_t sentences, size_t batch_size) {
  TaskValidation v;
  Model& model = *built_.model;
  // Teacher-forced dev losses (no noise, no dropout) and the mixture's usage.
  Tape tape(d_);
  tape.set_training(false);
  tape.set_recording(false);
  const MixtureRun run = model.default_run();
  std::map<std::string, double> dev_terms;
  AlphaFrames alpha_frames;  // the valid dev frames' alpha, teacher-forced
  size_t seen = 0;
  const size_t n_dev = sentences == 0 ? dev_.sequences.size() : std::min(sentences, dev_.sequences.size());
  for (size_t first = 0; first < n_dev; first += batch_size) {
    DeviceBatch b = upload_batch(d_, dev_enc_, index_range(first, batch_size, n_dev));
    Outputs out = model.forward(tape, b.model, run);
    LossTargets targets = b.targets;
    targets.regression = regression_;
    LossTerms terms = model.losses(tape, out, targets);
    for (const auto& [name, t] : terms) dev_terms[name] += t.value().to_host()[0] * (double)b.indices.size();
    seen += b.indices.size();
    if (out.has("alpha")) {
      const Tensor& a = out.get("alpha").value();
      const size_t T = a.dim(1), K = a.dim(2);
      std::vector<float> alpha = a.to_host();
      std::vector<int32_t> len = b.model.trg_lengths.to_host_i32();
      alpha_frames.experts = K;
      for (size_t bi = 0; bi < len.size(); ++bi) {
        const float* first_row = alpha.data() + bi * T * K;
        alpha_frames.alpha.insert(alpha_frames.alpha.end(), first_row, first_row + (size_t)len[bi] * K);
      }
    }
    tape.clear();
  }
  for (const auto& kv : dev_terms) v.line["dev"][kv.first] = kv.second / (double)seen;
  if (alpha_frames.frames() > 0) {
    const ExpertUsage usage = expert_usage(alpha_frames);
    v.line["expert_usage"] = usage.mean_alpha;           // mean alpha per expert over valid dev frames
    v.line["expert_argmax_share"] = usage.argmax_share;  // share of frames where the expert has the top alpha
    v.line["alpha_max_mean"] = usage.max_alpha_mean;     // 1: one-hot, 1/K: uniform
  }
  PoseEvalOptions eo;
  eo.batch_size = batch_size;
  eo.first_n = n_dev;
  const PoseEvalResult dtw = evaluate_dtw(d_, model, run, dev_enc_, eo);
  v.line["dtw"] = dtw.dtw;
  v.line["dtw_sequences"] = dtw.sequences;
  v.metric = dtw.dtw;
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(4);
  s << "dev DTW " << dtw.dtw;
  v.summary = s.str() + " on " + std::to_string(dtw.sequences) + " sequences";
  return v;
}

}  // namespace

std::unique_ptr<TrainTask> make_pose_task(Device& device, const ConfigNode& root, const TrainingConfig& cfg,
                                          const DataConfig& data) {
  return std::make_unique<PoseTask>(device, root, cfg, data);
}

}  // namespace momp
