// The translator task of the trainer (experiments/train/task.hpp): the back-translation
// evaluator (layers/sign_translator.hpp) trained on ground-truth skeletons, as SLT trains it:
// frames in, the CTC gloss loss "ctc" on the encoder and the summed token cross-entropy
// "translation" on the decoder. The dev metric is BLEU-4 of greedy (or the config's beam)
// readings against the source sentences, higher is better; validations.jsonl also gets BLEU-1..3,
// ROUGE-L, gloss WER and the teacher-forced dev losses.
#include <algorithm>

#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/back_translation.hpp"
#include "experiments/eval/pose_batch.hpp"
#include "experiments/train/task.hpp"

namespace momp {

namespace {

class TranslatorTask : public TrainTask {
 public:
  TranslatorTask(Device& device, const ConfigNode& root, const TrainingConfig& cfg, const DataConfig& data)
      : d_(device) {
    if (data.src != "text")
      root.section("data").fail("src",
                                "a back-translation model reads poses into text: data.src must be text");
    if (cfg.eval_metric != "bleu4")
      root.section("training").fail("eval_metric", "a back-translation model is selected by bleu4");
    decode_ = TextDecodeOptions::from_yaml(root.child("testing"));
    train_ = data.load("train");
    dev_ = data.load("dev");
    vocabs_ = load_run_vocabularies(data, train_);
    // The pose models' encoding of the text side: the sentences with </s>, and the glosses.
    train_enc_ = encode_split(train_, vocabs_, "text");
    dev_enc_ = encode_split(dev_, vocabs_, "text");
    ModelSizes sizes = translator_sizes(vocabs_);
    sizes.batch = cfg.batch_size;
    sizes.length = train_.max_frames();
    built_ = build_translator(root.section("model"), sizes, &device, cfg.random_seed);
  }

  ParamGroups& groups() override { return *built_.groups; }
  MixtureRun default_run() const override { return {}; }
  std::vector<size_t> train_lengths() const override {
    // PT's pools sort by source length; here the source is the frames.
    std::vector<size_t> out;
    for (const Sequence& q : train_.sequences) out.push_back(q.frames);
    return out;
  }
  std::string data_summary() const override {
    return "train " + std::to_string(train_.sequences.size()) + ", dev " +
           std::to_string(dev_.sequences.size()) + " sequences (poses -> text); vocabularies text " +
           std::to_string(vocabs_.source.size()) + ", gloss " + std::to_string(vocabs_.gloss.size()) + " (" +
           vocabs_.origin + ")";
  }
  void write_run_files(RunDir& dir) const override {
    vocabs_.source.save(dir.file("src_vocab.txt"));
    vocabs_.gloss.save(dir.file("gloss_vocab.txt"));
    const size_t max_frames = train_.max_frames();
    nlohmann::json stats = {{"train_sequences", train_.sequences.size()},
                            {"max_train_frames", max_frames},
                            {"src", "skels"},
                            {"trg", "text"}};
    dir.write_file("data_stats.json", stats.dump(2) + "\n");
  }
  size_t forward(Tape& tape, const MixtureRun&, const std::vector<size_t>& indices, uint64_t,
                 StepForward& f) override {
    TranslatorBatch batch = upload(train_enc_, indices);
    f.out = built_.model->forward(tape, batch);
    f.terms = built_.model->losses(tape, f.out, batch);
    size_t frames = 0;
    for (size_t i : indices) frames += train_.sequences[i].frames;
    return frames;
  }
  TaskValidation validate(size_t sentences, size_t batch_size) override {
    TaskValidation v;
    const size_t n = sentences == 0 ? dev_.sequences.size() : std::min(sentences, dev_.sequences.size());
    // Teacher-forced dev losses (eval mode).
    Tape tape(d_);
    tape.set_training(false);
    tape.set_recording(false);
    std::map<std::string, double> dev_terms;
    for (size_t first = 0; first < n; first += batch_size) {
      const std::vector<size_t> idx = index_range(first, batch_size, n);
      TranslatorBatch batch = upload(dev_enc_, idx);
      Outputs out = built_.model->forward(tape, batch);
      for (const auto& [name, t] : built_.model->losses(tape, out, batch))
        dev_terms[name] += t.value().to_host()[0] * (double)idx.size();
      tape.clear();
    }
    for (const auto& kv : dev_terms) v.line["dev"][kv.first] = kv.second / (double)n;
    TextDecodeOptions o = decode_;
    o.batch_size = batch_size;
    const Readings r = read_back(d_, *built_.model, vocabs_, sequence_pointers(dev_.sequences, n), 1, o);
    const BackTranslationScores scores = score_against(r, dev_);
    v.line["bt"] = scores.to_json();
    v.line["example"] = {{"reference", n == 0 ? "" : dev_.sequences[0].text},
                         {"reading", r.text.empty() ? "" : r.text[0]}};
    v.metric = scores.bleu[3];
    v.summary = "dev " + scores.line() + " on " + std::to_string(n) + " sequences";
    return v;
  }
  bool lower_is_better() const override { return false; }
  std::string module_of(const std::string& param) const override {
    for (const char* part : {"frame_embed", "frame_norm", "encoder", "recognition_head"})
      if (param.rfind(std::string(part) + ".", 0) == 0) return "encoder";
    return "decoder";
  }

 private:
  TranslatorBatch upload(const EncodedSplit& enc, const std::vector<size_t>& indices) {
    std::vector<TranslatorExample> ex;
    for (size_t i : indices)
      ex.push_back({&enc.split->sequences[i], &enc.src[i], enc.gloss.empty() ? nullptr : &enc.gloss[i]});
    return upload_translator_batch(d_, ex, 1, vocabs_);
  }

  Device& d_;
  TextDecodeOptions decode_;
  Split train_, dev_;
  RunVocabularies vocabs_;
  EncodedSplit train_enc_, dev_enc_;
  BuiltTranslator built_;
};

}  // namespace

std::unique_ptr<TrainTask> make_translator_task(Device& device, const ConfigNode& root,
                                                const TrainingConfig& cfg, const DataConfig& data) {
  return std::make_unique<TranslatorTask>(device, root, cfg, data);
}

}  // namespace momp
