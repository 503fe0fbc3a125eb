// The back-translation evaluator (layers/sign_translator.hpp, experiments/eval/back_translation.hpp,
// docs/evaluation.md): its outputs and loss terms, its batches, that the trainer teaches it to
// read a tiny corpus (greedy and beam), that its BLEU is `momp score`'s, and `momp test` with
// testing.bt_model.
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/ag_ops.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/eval/back_translation.hpp"
#include "experiments/train/trainer.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"
#include "tests/train_fixtures.hpp"

using namespace momp;
using momp::test::TempDir;
using momp::test::test_device;
using momp::test::tiny_corpus;

namespace {

const char* kTranslator = R"(
model:
  type: sign_language_transformer
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
)";

ConfigNode model_node(const std::string& yaml) {
  return ConfigNode::load_string(yaml, "bt.yaml").section("model");
}

/// A sequence of n frames whose joint values are f(t, j), counter t / n.
Sequence sequence(size_t n, float base) {
  Sequence q;
  q.frames = n;
  q.values.resize(n * kFrameValues);
  for (size_t t = 0; t < n; ++t) {
    for (size_t j = 0; j < (size_t)kJointValues; ++j)
      q.values[t * kFrameValues + j] = base + 0.01f * (float)t + 0.001f * (float)j;
    q.values[t * kFrameValues + kJointValues] = (float)t / (float)n;
  }
  return q;
}

/// The tiny corpus with a translator (or `model`) and a training section.
ConfigNode translator_config(const std::string& run_dir, const std::string& training) {
  const std::string& c = tiny_corpus();
  std::ostringstream y;
  y << "data: {src: text, train: " << c << "/train, dev: " << c << "/dev, test: " << c << "/test}\n"
    << kTranslator << "training:\n  model_dir: " << run_dir
    << "\n  batch_size: 8\n  validation_sentences: 0\n  eval_metric: bleu4\n  logging_freq: 50\n"
    << "  diagnose_gradients: false\n"
    << training;
  return ConfigNode::load_string(y.str(), "bt.yaml");
}

TrainResult train(const ConfigNode& root) {
  TrainOptions o;
  o.log = nullptr;
  Trainer t(test_device(), root, o);
  return t.run();
}

/// Trains the tiny translator once per process (about 15 s on 2 cores).
const std::string& trained_translator() {
  static const std::string dir = [] {
    const std::string d =
        (std::filesystem::temp_directory_path() / ("momp-bt-run-" + std::to_string(::getpid()))).string();
    std::filesystem::remove_all(d);
    train(translator_config(d,
                            "  learning_rate: 0.003\n  max_steps: 400\n  validation_freq: 400\n"
                            "  scheduling: none\n"));
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(
          std::filesystem::temp_directory_path() / ("momp-bt-run-" + std::to_string(::getpid())), ec);
    });
    return d;
  }();
  return dir;
}

}  // namespace

TEST_CASE("back-translation: outputs and loss terms have the documented shapes and values", "[bt]") {
  Device& d = test_device();
  const size_t V = 11, G = 7;
  BuiltTranslator bt = build_translator(model_node(kTranslator), {V, G, (size_t)kJointValues}, &d, 3);
  RunVocabularies vocabs;
  vocabs.source = Vocabulary::build(Vocabulary::Kind::source, {"a b c d e f g"});
  vocabs.gloss = Vocabulary::build(Vocabulary::Kind::gloss, {"A B C D"});
  const Vocabulary& text = vocabs.source;
  REQUIRE(text.size() == V);
  Sequence q1 = sequence(9, 0.1f), q2 = sequence(5, -0.2f);
  const std::vector<int32_t> t1 = text.encode("a b c"), t2 = text.encode("d"), g1 = {3, 4}, g2 = {5};
  TranslatorBatch b = upload_translator_batch(d, {{&q1, &t1, &g1}, {&q2, &t2, &g2}}, 1, vocabs);
  Tape tape(d);
  tape.set_training(false);
  Outputs out = bt.model->forward(tape, b);
  CHECK(out.get("memory").shape() == Shape{2, 9, 32});
  CHECK(out.get("ctc_logits").shape() == Shape{2, 9, G});
  CHECK(out.get("text_logits").shape() == Shape{2, 4, V});
  LossTerms terms = bt.model->losses(tape, out, b);
  REQUIRE(terms.size() == 2);
  CHECK(terms[0].first == "ctc");
  CHECK(terms[1].first == "translation");
  // The translation term: -log p of each target token (pad ignored), summed, / B.
  const std::vector<float> logits = out.get("text_logits").value().to_host();
  const std::vector<int32_t> target = b.text_target.to_host_i32();
  double sum = 0;
  for (size_t r = 0; r < target.size(); ++r) {
    if (target[r] == text.pad()) continue;
    const float* row = logits.data() + r * V;
    double mx = -INFINITY, e = 0;
    for (size_t v = 0; v < V; ++v) mx = std::max(mx, (double)row[v]);
    for (size_t v = 0; v < V; ++v) e += std::exp(row[v] - mx);
    sum += mx + std::log(e) - row[target[r]];
  }
  CHECK(terms[1].second.value().to_host()[0] == Approx(sum / 2).epsilon(1e-5));
  // Without gloss data there is no recognition head, and no ctc term.
  BuiltTranslator plain = build_translator(model_node(kTranslator), {V, 0, (size_t)kJointValues}, &d, 3);
  CHECK_FALSE(plain.model->has_recognition());
  TranslatorBatch nb = upload_translator_batch(d, {{&q1, &t1}, {&q2, &t2}}, 1, vocabs);
  Outputs o2 = plain.model->forward(tape, nb);
  CHECK_FALSE(o2.has("ctc_logits"));
  CHECK(plain.model->losses(tape, o2, nb).size() == 1);
}

TEST_CASE("back-translation: batches shift the text by one, drop the counter and step through frames",
          "[bt]") {
  Device& d = test_device();
  RunVocabularies vocabs;
  vocabs.source = Vocabulary::build(Vocabulary::Kind::source, {"x y z"});
  const Vocabulary& text = vocabs.source;
  Sequence q = sequence(7, 0.5f);
  const std::vector<int32_t> ids = text.encode("y z");  // y z </s>
  TranslatorBatch b = upload_translator_batch(d, {{&q, &ids}}, 3, vocabs);
  CHECK(b.frames.shape() == Shape{1, 3, (size_t)kJointValues});  // frames 0, 3, 6
  CHECK(b.frame_lengths.to_host_i32() == std::vector<int32_t>{3});
  const std::vector<float> f = b.frames.to_host();
  CHECK(f[kJointValues + 0] == q.frame(3)[0]);
  CHECK(f[2 * kJointValues + 149] == q.frame(6)[149]);
  CHECK(b.text_input.to_host_i32() == std::vector<int32_t>{text.bos(), ids[0], ids[1]});
  CHECK(b.text_target.to_host_i32() == ids);
  CHECK(b.text_lengths.to_host_i32() == std::vector<int32_t>{3});
  CHECK_FALSE(b.gloss.defined());
}

TEST_CASE("back-translation: the trainer teaches the evaluator to read a tiny corpus", "[bt][slow]") {
  Device& d = test_device();
  TrainedTranslator bt = load_trained_translator(d, trained_translator());
  const ConfigNode root = translator_config(trained_translator(), "  max_steps: 1\n");
  const Split train = DataConfig::from_config(root).load("train");
  std::vector<std::string> text, gloss;
  for (const Sequence& q : train.sequences) text.push_back(q.text), gloss.push_back(q.gloss);
  const Readings r = bt.read(d, sequence_pointers(train.sequences), 1);
  const BackTranslationScores s = score_readings(r, text, gloss);
  INFO("train readings: " << s.line() << "\nfirst: '" << r.text[0] << "' for '" << text[0] << "'");
  CHECK(s.bleu[3] > 60.0);
  CHECK(s.wer >= 0.0);
  CHECK(s.wer < 40.0);
  // An untrained evaluator reads nothing of it: the score comes from training.
  BuiltTranslator fresh = build_translator(model_node(kTranslator), translator_sizes(bt.vocabs), &d, 5);
  const BackTranslationScores f = score_readings(
      read_back(d, *fresh.model, bt.vocabs, sequence_pointers(train.sequences), 1, bt.decode), text, gloss);
  CHECK(f.bleu[3] < 5.0);

  // Beam search (width 3, length penalty alpha 1) reads it as well; greedy reads the same twice.
  TextDecodeOptions beam3 = bt.decode;
  beam3.beam_size = 3;
  beam3.alpha = 1.0;
  const Readings wide =
      read_back(d, *bt.built.model, bt.vocabs, sequence_pointers(train.sequences), 1, beam3);
  CHECK(score_readings(wide, text, gloss).bleu[3] > 50.0);
  CHECK(read_back(d, *bt.built.model, bt.vocabs, sequence_pointers(train.sequences), 1, bt.decode).text ==
        r.text);
}

TEST_CASE("back-translation: its BLEU and ROUGE-L are momp score's on the same lines", "[bt][slow]") {
  Device& d = test_device();
  TrainedTranslator bt = load_trained_translator(d, trained_translator());
  const ConfigNode root = translator_config(trained_translator(), "  max_steps: 1\n");
  const Split dev = DataConfig::from_config(root).load("dev");
  const Readings r = bt.read(d, sequence_pointers(dev.sequences), 1);
  TempDir tmp("bt-score");
  std::ofstream hyp(tmp / "hyp.txt"), ref(tmp / "ref.txt");
  std::vector<std::string> text, gloss;
  for (size_t i = 0; i < dev.sequences.size(); ++i) {
    hyp << r.text[i] << "\n";
    ref << dev.sequences[i].text << "\n";
    text.push_back(dev.sequences[i].text);
    gloss.push_back(dev.sequences[i].gloss);
  }
  hyp.close();
  ref.close();
  const BackTranslationScores s = score_readings(r, text, gloss);
  const auto out =
      test::run_command(std::string(MOMP_BINARY) + " score --hyp " + test::quoted(tmp / "hyp.txt") +
                        " --ref " + test::quoted(tmp / "ref.txt") + " 2>&1");
  REQUIRE(out.status == 0);
  std::istringstream lines(out.output);
  std::map<std::string, double> printed;
  for (std::string name; lines >> name;) lines >> printed[name];
  for (int n = 0; n < 4; ++n)
    CHECK(printed.at("BLEU-" + std::to_string(n + 1)) == Approx(s.bleu[n]).margin(0.005));
  CHECK(printed.at("ROUGE-L") == Approx(s.rouge_l).margin(0.005));
}

TEST_CASE("back-translation: momp test reads a pose model's poses back and refuses a low ceiling",
          "[bt][slow]") {
  TempDir tmp("bt-momp-test");
  const std::string& c = tiny_corpus();
  std::ofstream cfg(tmp / "pt.yaml");
  cfg << "data: {src: text, train: " << c << "/train, dev: " << c << "/dev, test: " << c << "/test}\n"
      << "model:\n  type: progressive_transformer\n"
      << "  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}\n"
      << "  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}\n"
      << "training: {model_dir: " << (tmp / "run") << ", batch_size: 8, max_steps: 6, validation_freq: 6, "
      << "validation_sentences: 4, logging_freq: 3, diagnose_gradients: false}\n"
      << "testing: {bt_model: " << trained_translator() << "}\n";
  cfg.close();
  train(ConfigNode::load_file(tmp / "pt.yaml"));
  const std::string test = std::string(MOMP_BINARY) + " test " + test::quoted(tmp / "pt.yaml");
  // Four unseen dev sentences are beyond an evaluator trained on 24: no floor for the first run.
  const auto ok = test::run_command(test + " --set testing.bt_bleu4_floor=0 2>&1");
  INFO(ok.output);
  REQUIRE(ok.status == 0);
  CHECK(ok.output.find("ground truth (ceiling)") != std::string::npos);
  std::ifstream in(tmp / "run/test_best.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* split : {"dev", "test"}) {
    CHECK(j.at(split).at("bt_ground_truth").at("sentences").get<size_t>() == 4);
    for (const char* timing : {"gt", "free"}) {
      const nlohmann::json& bt = j.at(split).at(timing).at("bt");
      CHECK(bt.at("sentences").get<size_t>() == 4);
      CHECK(bt.contains("rouge_l"));
      CHECK(bt.contains("wer"));
    }
  }
  // A floor above the ceiling: the scores are printed, and the result refused with exit 4.
  const auto refused = test::run_command(test + " --set testing.bt_bleu4_floor=101 2>&1");
  INFO(refused.output);
  CHECK(refused.status == 4);
  CHECK(refused.output.find("below testing.bt_bleu4_floor") != std::string::npos);
}
