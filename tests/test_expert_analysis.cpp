// Expert analysis (experiments/eval/expert_analysis.hpp, docs/evaluation.md): entropy, NMI and
// purity on hand-computed and random labellings, usage figures, the frame-label alignment of
// recorded alpha, the deactivation study's scorer path, exactly which frames a deactivated
// expert changes in argmax mode on a teacher-forced r, and `momp test --experts` on a tiny run.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>

#include <nlohmann/json.hpp>

#include "core/host_rng.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/expert_analysis.hpp"
#include "experiments/train/trainer.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"
#include "tests/train_fixtures.hpp"

using namespace momp;
using momp::test::TempDir;
using momp::test::test_device;
using momp::test::tiny_corpus;

namespace {

/// AlphaFrames whose argmax is `top` per frame (K experts): alpha 0.6 on top, the rest shared.
AlphaFrames frames_with_argmax(const std::vector<int>& top, size_t K, const std::vector<int>& primitive) {
  AlphaFrames f;
  f.experts = K;
  f.primitive = primitive;
  for (int k : top)
    for (size_t j = 0; j < K; ++j) f.alpha.push_back((int)j == k ? 0.6f : 0.4f / (float)(K - 1));
  return f;
}

/// A tiny MOMP model (K = 3) in the given mixture mode.
std::string tiny_momp_yaml(const std::string& mode) {
  const std::string stack = "    num_layers: 1\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n";
  const std::string net =
      "      hidden_size: 6\n      num_layers: 1\n      num_heads: 2\n      ff_size: 10\n";
  return "model:\n  type: momp\n  encoder:\n" + stack + "  decoder:\n" + stack +
         "  pose_head:\n    num_experts: 3\n    mode: " + mode + "\n    expert:\n" + net + "    gating:\n" +
         net;
}

/// The tiny corpus's dev split with the vocabularies of its train split, and a model built on them.
struct TinyDev {
  ConfigNode root;
  DataConfig data;
  Split train, dev;
  RunVocabularies vocabs;
  EncodedSplit enc;
  BuiltModel built;
  explicit TinyDev(const std::string& model_yaml, int skip_frames = 1)
      : root(ConfigNode::load_string(
            "data: {src: text, train: " + tiny_corpus() + "/train, dev: " + tiny_corpus() + "/dev, test: " +
                tiny_corpus() + "/test, skip_frames: " + std::to_string(skip_frames) + "}\n" + model_yaml,
            "tiny.yaml")),
        data(DataConfig::from_config(root)),
        train(data.load("train")),
        dev(data.load("dev")),
        vocabs(load_run_vocabularies(data, train)),
        enc(encode_split(dev, vocabs, "text")),
        built(build_model(root.section("model"), {vocabs.source.size(), vocabs.gloss.size(), kFrameValues},
                          &test_device(), 7)) {}
};

}  // namespace

TEST_CASE("entropy, NMI and purity of small hand-computed labellings", "[experts]") {
  CHECK(entropy_nats({1, 1}) == Approx(std::log(2.0)));
  CHECK(entropy_nats({2, 1, 1, 0}) == Approx(-(0.5 * std::log(0.5) + 2 * 0.25 * std::log(0.25))));
  CHECK(entropy_nats({5}) == 0.0);
  CHECK_THROWS_WITH(entropy_nats({0, 0}), Catch::Contains("zero"));

  // Clusters {0,0,0,1,1,1} against classes {0,0,1,1,1,1}: n_00 = 2, n_01 = 1, n_11 = 3.
  const LabelAgreement a = label_agreement({0, 0, 0, 1, 1, 1}, {0, 0, 1, 1, 1, 1});
  const double mi = 2.0 / 6 * std::log(6.0 * 2 / (3 * 2)) + 1.0 / 6 * std::log(6.0 * 1 / (3 * 4)) +
                    3.0 / 6 * std::log(6.0 * 3 / (3 * 4));
  const double h_cluster = std::log(2.0),
               h_class = -(1.0 / 3 * std::log(1.0 / 3) + 2.0 / 3 * std::log(2.0 / 3));
  CHECK(a.frames == 6);
  CHECK(a.clusters == 2);
  CHECK(a.classes == 2);
  CHECK(a.mutual_information == Approx(mi));
  CHECK(a.nmi == Approx(mi / ((h_cluster + h_class) / 2)));
  CHECK(a.nmi == Approx(0.478704).epsilon(1e-5));  // the same formula evaluated in Python
  CHECK(a.purity == Approx(5.0 / 6));              // cluster 0: two of class 0; cluster 1: three of class 1
  // Purity is of the clusters: one cluster holding everything is as pure as its largest class.
  CHECK(label_agreement({4, 4, 4, 4}, {0, 1, 1, 2}).purity == Approx(0.5));
  CHECK(label_agreement({4, 4, 4, 4}, {0, 1, 1, 2}).nmi == 0.0);
  CHECK(label_agreement({4, 4}, {7, 7}).nmi == 1.0);  // one label each side: a perfect match
  CHECK_THROWS_WITH(label_agreement({0, 1}, {0}), Catch::Contains("2 cluster labels for 1"));
}

TEST_CASE("NMI and purity are 1 for a perfect labelling, also with permuted label names", "[experts]") {
  HostRng rng(3);
  std::vector<int> clusters(500), classes(500), renamed(500);
  const int names[5] = {17, 3, 42, 0, 9};  // class of cluster c, a permutation of arbitrary names
  for (size_t i = 0; i < clusters.size(); ++i) {
    clusters[i] = (int)(rng.next() % 5);
    classes[i] = clusters[i];
    renamed[i] = names[clusters[i]];
  }
  for (const auto* labels : {&classes, &renamed}) {
    const LabelAgreement a = label_agreement(clusters, *labels);
    CHECK(a.nmi == Approx(1.0));
    CHECK(a.purity == 1.0);
    CHECK(a.classes == 5);
  }
  // A lossy labelling is not perfect: two clusters share one class name.
  std::vector<int> merged = classes;
  for (int& c : merged) c = c == 4 ? 3 : c;
  CHECK(label_agreement(clusters, merged).nmi < 0.99);
  CHECK(label_agreement(clusters, merged).purity == 1.0);  // still pure: every cluster has one class
  CHECK(label_agreement(merged, clusters).purity < 1.0);   // the merged cluster is not
}

TEST_CASE("shuffled labels give NMI about 0 on a large random labelling, rest frames left out", "[experts]") {
  HostRng rng(11);
  const size_t N = 40000, K = 8;
  std::vector<int> top(N), primitive(N);
  for (size_t i = 0; i < N; ++i) {
    top[i] = (int)(rng.next() % K);
    // Every labelled frame's primitive is a function of its expert (2 experts per primitive);
    // one frame in five is rest (-1), with a random expert, and must not count.
    primitive[i] = rng.next() % 5 == 0 ? -1 : top[i] / 2;
  }
  const AlphaFrames f = frames_with_argmax(top, K, primitive);
  const PrimitiveAgreement a = primitive_agreement(f, 1);
  const size_t labelled =
      (size_t)std::count_if(primitive.begin(), primitive.end(), [](int p) { return p >= 0; });
  CHECK(a.actual.frames == labelled);
  CHECK(a.shuffled.frames == labelled);
  CHECK(a.actual.purity == 1.0);  // every expert maps to one primitive
  // I = H(primitive), the entropies near log 8 and log 4 (frequencies are not exactly uniform).
  CHECK(a.actual.nmi == Approx(2 * std::log(4.0) / (std::log(8.0) + std::log(4.0))).margin(2e-3));
  CHECK(a.shuffled.nmi < 0.005);
  CHECK(a.shuffled.purity == Approx(0.25).margin(0.02));  // four equally frequent primitives
  // Fixed seed: the same permutation; another seed, another one.
  CHECK(primitive_agreement(f, 1).shuffled.mutual_information == a.shuffled.mutual_information);
  CHECK(primitive_agreement(f, 2).shuffled.mutual_information != a.shuffled.mutual_information);
  // Two independent random labellings agree by chance only.
  std::vector<int> other(N);
  for (int& o : other) o = (int)(rng.next() % 24);
  CHECK(label_agreement(top, other).nmi < 0.005);
}

TEST_CASE("usage: mean alpha, argmax share, mean max alpha and argmax entropy by hand", "[experts]") {
  AlphaFrames f;
  f.experts = 2;
  f.alpha = {0.75f, 0.25f, 0.25f, 0.75f, 0.5f, 0.5f, 1.0f, 0.0f};  // the tie goes to the first
  CHECK(argmax_experts(f) == std::vector<int>{0, 1, 0, 0});
  const ExpertUsage u = expert_usage(f);
  CHECK(u.frames == 4);
  CHECK(u.mean_alpha[0] == Approx(0.625));
  CHECK(u.mean_alpha[1] == Approx(0.375));
  CHECK(u.argmax_share == std::vector<double>{0.75, 0.25});
  CHECK(u.max_alpha_mean == Approx(0.75));
  const double h = -(0.75 * std::log(0.75) + 0.25 * std::log(0.25));
  CHECK(u.argmax_entropy == Approx(h));
  CHECK(u.argmax_entropy_normalised == Approx(h / std::log(2.0)));
}

TEST_CASE(
    "argmax mode, teacher-forced: deactivating expert k changes exactly the frames where k was the argmax",
    "[experts]") {
  Device& d = test_device();
  auto root = ConfigNode::load_string(tiny_momp_yaml("argmax"), "tiny.yaml");
  BuiltModel built = build_model(root.section("model"), {11, 7, 151}, &d, 5);
  Model& model = *built.model;
  const size_t B = 3, S = 4, T = 12, K = 3;
  HostRng rng(23);
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(d, {B, S}, {4, 5, 6, 3, 7, 8, 3, 1, 9, 10, 3, 1});
  batch.src_lengths = Tensor::from_host_i32(d, {B}, {4, 3, 3});
  batch.trg_input = Tensor::from_host(d, {B, T, 151}, rng.uniform_vector(B * T * 151, -1.0, 1.0));
  const std::vector<int32_t> lengths = {12, 9, 7};
  batch.trg_lengths = Tensor::from_host_i32(d, {B}, lengths);

  Tape tape(d);
  tape.set_training(false);
  tape.set_recording(false);
  const MixtureRun run = model.default_run();
  REQUIRE(run.mode == MixtureMode::argmax);
  const Outputs full = model.forward(tape, batch, run);
  const std::vector<float> frames = full.get("frames").value().to_host();
  const std::vector<int32_t> choice = full.get("choice").value().to_host_i32();
  // The analysis's argmax over the valid frames is the mixture's own choice.
  AlphaFrames alpha;
  alpha.experts = K;
  const std::vector<float> a = full.get("alpha").value().to_host();
  std::vector<int> chosen;
  for (size_t b = 0; b < B; ++b)
    for (size_t t = 0; t < (size_t)lengths[b]; ++t) {
      alpha.alpha.insert(alpha.alpha.end(), a.begin() + (long)((b * T + t) * K),
                         a.begin() + (long)((b * T + t + 1) * K));
      chosen.push_back(choice[b * T + t]);
    }
  CHECK(argmax_experts(alpha) == chosen);

  size_t experts_chosen = 0, changed_total = 0;
  for (size_t k = 0; k < K; ++k) {
    MixtureRun off = run;
    off.masked_experts = {(int)k};
    const std::vector<float> masked = model.forward(tape, batch, off).get("frames").value().to_host();
    size_t where_k = 0;
    for (size_t b = 0; b < B; ++b)
      for (size_t t = 0; t < (size_t)lengths[b]; ++t) {
        const size_t row = (b * T + t) * 151;
        const bool changed = !std::equal(frames.begin() + (long)row, frames.begin() + (long)(row + 151),
                                         masked.begin() + (long)row);
        INFO("expert " << k << ", sequence " << b << ", frame " << t << ", argmax " << choice[b * T + t]);
        CHECK(changed == (choice[b * T + t] == (int)k));
        where_k += choice[b * T + t] == (int)k;
        changed_total += changed;
      }
    experts_chosen += where_k > 0;
  }
  // The check means something only if several experts are the argmax somewhere.
  CHECK(experts_chosen >= 2);
  CHECK(changed_total == (size_t)std::accumulate(lengths.begin(), lengths.end(), 0));
}

TEST_CASE("recorded alpha: one row per predicted frame, labelled with the ground-truth frame it produces",
          "[experts]") {
  TinyDev t(tiny_momp_yaml("blend"));
  Model& model = *t.built.model;
  const MixtureRun run = model.default_run();
  CHECK(mixture_experts(test_device(), model, run, t.enc) == 3);
  PoseEvalOptions o;
  o.batch_size = 3;  // two batches for the 4 dev sequences
  const AlphaFrames f = record_alpha(test_device(), model, run, t.enc, o);
  CHECK(f.experts == 3);
  CHECK(f.sequences == t.dev.sequences.size());
  // Position t produces frame t + 1: the labels are frames 1..N-1 of every sequence in order.
  std::vector<int> expected;
  std::vector<size_t> first_row;
  for (const Sequence& q : t.dev.sequences) {
    REQUIRE(q.prim.size() == q.frames);
    first_row.push_back(expected.size());
    expected.insert(expected.end(), q.prim.begin() + 1, q.prim.end());
  }
  CHECK(f.primitive == expected);
  CHECK(f.frames() == expected.size());
  CHECK(std::count(expected.begin(), expected.end(), -1) > 0);  // rest frames are there to leave out
  for (size_t i = 0; i < f.frames(); ++i) {
    const double sum =
        std::accumulate(f.alpha.begin() + (long)(i * 3), f.alpha.begin() + (long)(i * 3 + 3), 0.0);
    REQUIRE(sum == Approx(1.0).epsilon(1e-5));
  }
  // The first predicted frame of a gt decode reads ground-truth frame 0 exactly as teacher
  // forcing does, so its alpha is the teacher-forced alpha at position 0.
  Tape tape(test_device());
  tape.set_training(false);
  tape.set_recording(false);
  DeviceBatch batch = upload_batch(test_device(), t.enc, index_range(0, 4, 4));
  const Tensor tf = model.forward(tape, batch.model, run).get("alpha").value();
  const std::vector<float> tf_alpha = tf.to_host();
  for (size_t b = 0; b < 4; ++b)
    for (size_t k = 0; k < 3; ++k) {
      INFO("sequence " << b << ", expert " << k);
      CHECK(f.alpha[first_row[b] * 3 + k] == Approx(tf_alpha[b * tf.dim(1) * 3 + k]).margin(1e-5));
    }
  // With skip_frames 2 the kept frames are 0, 2, 4, ...: position t produces kept frame t + 1,
  // ground-truth frame 2 (t + 1) of the full-rate labels.
  TinyDev skipped(tiny_momp_yaml("blend"), 2);
  const AlphaFrames f2 = record_alpha(test_device(), *skipped.built.model, run, skipped.enc, o);
  std::vector<int> expected2;
  for (const Sequence& q : t.dev.sequences)
    for (size_t frame = 2; frame < q.frames; frame += 2) expected2.push_back(q.prim[frame]);
  CHECK(f2.primitive == expected2);
  // Without a mixture there is no analysis, and the error says why.
  TinyDev pt(
      "model:\n  type: progressive_transformer\n  encoder: {num_layers: 1, num_heads: 2, hidden_size: 8, "
      "ff_size: 12}\n"
      "  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 12}\n");
  CHECK_THROWS_WITH(
      mixture_experts(test_device(), *pt.built.model, pt.built.model->default_run(), pt.enc),
      Catch::Contains("mixture of motion primitives") && Catch::Contains("progressive_transformer"));
}

TEST_CASE("deactivation study: each expert masked in turn, its DTW change, the scorer sees every decode",
          "[experts]") {
  TinyDev t(tiny_momp_yaml("blend"));
  Model& model = *t.built.model;
  const MixtureRun run = model.default_run();
  PoseEvalOptions o;
  o.batch_size = 4;
  size_t calls = 0;
  // A simple scorer: the produced frames and the mean of the first joint value over them.
  SequenceScorer scorer = [&](const std::vector<Sequence>& produced) {
    ++calls;
    REQUIRE(produced.size() == t.dev.sequences.size());
    double frames = 0, x = 0;
    for (size_t i = 0; i < produced.size(); ++i) {
      CHECK(produced[i].id == t.dev.sequences[i].id);
      CHECK(produced[i].frames == t.dev.sequences[i].frames - 1);  // gt timing, seed frame left out
      for (size_t f = 0; f < produced[i].frames; ++f) x += produced[i].frame(f)[0];
      frames += (double)produced[i].frames;
    }
    return std::map<std::string, double>{{"frames", frames}, {"mean_x", x / frames}};
  };
  const DeactivationStudy s = deactivation_study(test_device(), model, run, 3, t.enc, o, scorer);
  CHECK(calls == 4);  // the full mixture, then each of 3 experts masked
  REQUIRE(s.experts.size() == 3);
  CHECK(s.sequences == 4);
  CHECK(s.dtw == Approx(evaluate_dtw(test_device(), model, run, t.enc, o).dtw));
  double mean_dtw = 0, mean_x = 0;
  for (size_t k = 0; k < 3; ++k) {
    const DeactivatedExpert& e = s.experts[k];
    INFO("expert " << k);
    CHECK(e.expert == (int)k);
    MixtureRun off = run;
    off.masked_experts = {(int)k};
    CHECK(e.dtw == Approx(evaluate_dtw(test_device(), model, off, t.enc, o).dtw));
    CHECK(e.dtw_change == Approx(e.dtw - s.dtw));
    CHECK(e.dtw != s.dtw);                       // a random mixture changes its output without any expert
    CHECK(e.score_changes.at("frames") == 0.0);  // gt timing keeps every length
    CHECK(e.score_changes.at("mean_x") == Approx(e.scores.at("mean_x") - s.scores.at("mean_x")));
    CHECK(e.scores.at("mean_x") != s.scores.at("mean_x"));
    mean_dtw += e.dtw_change / 3;
    mean_x += e.score_changes.at("mean_x") / 3;
  }
  CHECK(s.mean_dtw_change == Approx(mean_dtw));
  CHECK(s.mean_score_changes.at("mean_x") == Approx(mean_x));
  // An expert the run masks already is not studied again; without a scorer there are no scores.
  MixtureRun one_off = run;
  one_off.masked_experts = {1};
  const DeactivationStudy m = deactivation_study(test_device(), model, one_off, 3, t.enc, o);
  REQUIRE(m.experts.size() == 2);
  CHECK(m.experts[0].expert == 0);
  CHECK(m.experts[1].expert == 2);
  CHECK(m.scores.empty());
  CHECK(m.experts[0].scores.empty());
}

TEST_CASE("momp test --experts writes experts_best.json with the figures, refuses a model without a mixture",
          "[experts][cli]") {
  TempDir dir("experts");
  auto config = [&](const std::string& name, const std::string& model) {
    const std::string& c = tiny_corpus();
    const std::string path = dir / (name + ".yaml");
    std::ofstream(path) << "data: {src: text, train: " << c << "/train, dev: " << c << "/dev, test: " << c
                        << "/test}\n"
                        << model << "training:\n  model_dir: " << (dir / name) << "\n  batch_size: 8\n"
                        << "  validation_sentences: 4\n  max_steps: 4\n  validation_freq: 4\n";
    TrainOptions o;
    o.log = nullptr;
    Trainer(test_device(), ConfigNode::load_file(path), o).run();
    return path;
  };
  const std::string mixture = config("momp", tiny_momp_yaml("blend"));
  const auto r = momp::test::run_command(std::string(MOMP_BINARY) + " test " + momp::test::quoted(mixture) +
                                         " --experts 2>&1");
  INFO(r.output);
  REQUIRE(r.status == 0);
  CHECK(r.output.find("argmax expert vs primitive") != std::string::npos);
  std::ifstream in(dir / "momp/experts_best.json");
  REQUIRE(in);
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* key : {"checkpoint", "step", "split", "timing", "experts", "sequences", "frames", "usage",
                          "agreement", "deactivation"})
    CHECK(j.contains(key));
  CHECK(j.at("split") == "dev");
  CHECK(j.at("experts") == 3);
  const std::vector<double> usage = j.at("usage").at("mean_alpha");
  REQUIRE(usage.size() == 3);
  CHECK(std::accumulate(usage.begin(), usage.end(), 0.0) == Approx(1.0).epsilon(1e-5));
  const std::vector<double> share = j.at("usage").at("argmax_share");
  CHECK(std::accumulate(share.begin(), share.end(), 0.0) == Approx(1.0));
  const nlohmann::json& agree = j.at("agreement");
  for (const char* side : {"argmax_expert_vs_primitive", "shuffled_labels"}) {
    const double nmi = agree.at(side).at("nmi"), purity = agree.at(side).at("purity");
    CHECK((nmi >= 0.0 && nmi <= 1.0));
    CHECK((purity > 0.0 && purity <= 1.0));
  }
  CHECK(j.at("deactivation").at("experts").size() == 3);
  CHECK(j.at("deactivation").contains("mean_dtw_change"));
  // The trainer's validation line reports the same usage figures on teacher-forced dev frames.
  std::ifstream validations(dir / "momp/validations.jsonl");
  std::string last;
  for (std::string l; std::getline(validations, l);) last = l;
  REQUIRE(!last.empty());
  const nlohmann::json v = nlohmann::json::parse(last);
  const std::vector<double> tf_usage = v.at("expert_usage"), tf_share = v.at("expert_argmax_share");
  REQUIRE(tf_usage.size() == 3);
  CHECK(std::accumulate(tf_usage.begin(), tf_usage.end(), 0.0) == Approx(1.0).epsilon(1e-5));
  CHECK(std::accumulate(tf_share.begin(), tf_share.end(), 0.0) == Approx(1.0));
  CHECK((v.at("alpha_max_mean").get<double>() >= 1.0 / 3 && v.at("alpha_max_mean").get<double>() <= 1.0));

  const std::string pt = config("pt",
                                "model:\n  type: progressive_transformer\n"
                                "  encoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 12}\n"
                                "  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 12}\n");
  const auto e = momp::test::run_command(std::string(MOMP_BINARY) + " test " + momp::test::quoted(pt) +
                                         " --experts 2>&1");
  INFO(e.output);
  CHECK(e.status != 0);
  CHECK(e.output.find("mixture of motion primitives") != std::string::npos);
  CHECK(e.output.find("DTW-MJE") == std::string::npos);  // refused before the table's decodes
}
