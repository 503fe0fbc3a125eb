// The trainer (experiments/train, docs/training.md): stage plans, which gradients each step
// may and may not produce, bit-exact resume, interruption, a killed save, NaN detection, the
// run directory, and the PT models through the same loop. Everything trains a tiny model on a
// tiny synth-quickstart corpus rendered once per process.
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/ag_ops.hpp"
#include "core/checkpoint.hpp"
#include "core/optim.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/train/batches.hpp"
#include "experiments/train/objective.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/trainer.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"
#include "tests/train_fixtures.hpp"

using namespace momp;
using momp::test::TempDir;
using momp::test::test_device;
using momp::test::tiny_corpus;
namespace fs = std::filesystem;

namespace {

const char* kMompModel = R"(
model:
  type: momp
  gaussian_noise: true
  noise_rate: 5
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  pose_head:
    type: motion_primitives
    num_experts: 3
    expert: {hidden_size: 16, num_layers: 1, num_heads: 2, ff_size: 32}
    gating: {hidden_size: 16, num_layers: 1, num_heads: 2, ff_size: 32}
)";

const char* kPtModel = R"(
model:
  type: progressive_transformer
  gaussian_noise: true
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
)";

/// Refused when built: 2^16-wide stacks need terabytes of device memory.
const char* kHugeModel = R"(
model:
  type: progressive_transformer
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 65536, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 65536, ff_size: 64}
)";
const char* kPtMdnModel = R"(
model:
  type: progressive_transformer
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 32, ff_size: 64}
  pose_head: {type: mdn, num_components: 2}
)";

/// A whole config: the tiny corpus, `model`, and a training section with `training` lines.
ConfigNode tiny_config(const std::string& run_dir, const std::string& model, const std::string& training) {
  const std::string& c = tiny_corpus();
  std::ostringstream y;
  y << "data: {src: text, train: " << c << "/train, dev: " << c << "/dev, test: " << c << "/test}\n"
    << model << "training:\n  model_dir: " << run_dir << "\n  batch_size: 8\n  validation_sentences: 4\n"
    << "  logging_freq: 3\n"
    << training;
  return ConfigNode::load_string(y.str(), "tiny.yaml");
}

const char* kBcd = R"(  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0}
  group_learning_rates: {gating: 0.0001}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  max_steps: 12
  validation_freq: 6
)";

TrainResult train(const ConfigNode& root, TrainOptions o = {}) {
  o.log = nullptr;
  Trainer t(test_device(), root, o);
  return t.run();
}

/// Every tensor of a checkpoint file.
std::map<std::string, std::vector<float>> tensors_of(const std::string& path) {
  SafetensorsFile f(path);
  std::map<std::string, std::vector<float>> out;
  for (const auto& n : f.names()) out[n] = f.read(n);
  return out;
}

uint64_t step_of(const std::string& ckpt) {
  SafetensorsFile f(ckpt);
  return nlohmann::json::parse(f.metadata().at("momp")).at("step").get<uint64_t>();
}

/// One model built as the trainer builds it, with a batch of the first 8 train sequences.
struct Bench {
  ConfigNode root;
  TrainingConfig cfg;
  DataConfig data;
  Split train;
  RunVocabularies vocabs;
  EncodedSplit enc;
  BuiltModel built;
  DeviceBatch batch;
  explicit Bench(const std::string& model, const std::string& training = kBcd)
      : root(tiny_config("unused", model, training)),
        cfg(TrainingConfig::from_config(root)),
        data(DataConfig::from_config(root)),
        train(data.load("train")),
        vocabs(load_run_vocabularies(data, train)),
        enc(encode_split(train, vocabs, "text")),
        built(build_model(root.section("model"), {vocabs.source.size(), vocabs.gloss.size(), kFrameValues},
                          &test_device(), 3)),
        batch(upload_batch(test_device(), enc, index_range(0, 8, 24))) {}
  std::unique_ptr<Stage> stage() {
    std::vector<std::string> names;
    for (const auto& g : built.groups->all()) names.push_back(g->name());
    return build_stage(cfg.stage, {cfg.max_steps, built.model->default_run(), names});
  }
  /// Runs the objective of `plan` forward and backward (gradients zeroed first).
  StepForward step(const StepPlan& plan) {
    apply_plan(*built.groups, plan);
    for (const auto& g : built.groups->all()) g->zero_grad();
    Tape tape(test_device());
    tape.set_rng(5, 1);
    StepForward f = forward_objective(tape, *built.model, plan, batch, cfg);
    tape.backward(f.total);
    return f;
  }
  /// Squared gradient norm of the parameters whose names start with `prefix` ("" = all) in `group`.
  double grad_sq(const std::string& group, const std::string& prefix = "") const {
    const ParamGroup* g = built.groups->find(group);
    REQUIRE(g);
    std::vector<float> grads = g->grads().to_host();
    double s = 0;
    for (const auto& p : g->params())
      if (p->name.rfind(prefix, 0) == 0)
        for (size_t i = 0; i < shape_numel(p->shape); ++i)
          s += (double)grads[p->offset + i] * grads[p->offset + i];
    return s;
  }
};

}  // namespace

TEST_CASE("training: bcd plans F, F, F, G and anneals epsilon linearly", "[training]") {
  ConfigNode node =
      ConfigNode::load_string("stage: {type: bcd, eps_start: 0.5, eps_end: 0.1, eps_steps: 8}", "s.yaml")
          .section("stage");
  StageContext ctx;
  ctx.max_steps = 16;
  ctx.groups = {"main", "gating"};
  auto stage = build_stage(node, ctx);
  const char* phases = "FFFGFFFGFFFG";
  for (uint64_t s = 0; s < 12; ++s) {
    StepPlan p = stage->plan(s);
    INFO("step " << s);
    CHECK(p.phase == std::string(1, phases[s]));
    if (p.phase == "F") {
      CHECK(p.run.mode == MixtureMode::sample);
      CHECK(p.frozen_groups == std::set<std::string>{"gating"});
      CHECK(p.skipped_terms == std::set<std::string>{"balance", "variance"});
      const double expected = s >= 8 ? 0.1 : 0.5 + (0.1 - 0.5) * (double)s / 8.0;
      CHECK(p.run.epsilon == Approx(expected).margin(1e-7));
    } else {
      CHECK(p.run.mode == MixtureMode::blend);
      CHECK(p.frozen_groups == std::set<std::string>{"main"});
      CHECK(p.skipped_terms == std::set<std::string>{"ctc"});
    }
  }
  CHECK(stage->cycle() == 4);
  // em: the same cycle, F steps on the soft blend.
  auto em =
      build_stage(ConfigNode::load_string("stage: {type: em, f_per_g: 2}", "s.yaml").section("stage"), ctx);
  CHECK(em->plan(0).phase == "F");
  CHECK(em->plan(0).run.mode == MixtureMode::blend);
  CHECK(em->plan(2).phase == "G");
  // joint: nothing frozen, nothing skipped.
  auto joint = build_stage(ConfigNode(), ctx);
  CHECK(joint->plan(7).frozen_groups.empty());
  CHECK(joint->plan(7).skipped_terms.empty());
  // A model without a gating group cannot alternate; an unknown stage lists the registered ones.
  StageContext pt = ctx;
  pt.groups = {"main"};
  CHECK_THROWS_WITH(build_stage(node, pt), Catch::Contains("gating_group") && Catch::Contains("main"));
  CHECK_THROWS_WITH(
      build_stage(ConfigNode::load_string("stage: {type: nope}", "s.yaml").section("stage"), ctx),
      Catch::Contains("bcd") && Catch::Contains("joint") && Catch::Contains("em"));
}

TEST_CASE("training: batches are seeded, cover every sequence once and sort by source length", "[training]") {
  std::vector<size_t> lengths;
  for (size_t i = 0; i < 50; ++i) lengths.push_back((i * 7) % 13 + 1);
  TrainBatches a(lengths, 8, 3, true), b(lengths, 8, 3, true), c(lengths, 8, 4, true);
  CHECK(a.batches_per_epoch() == 7);
  CHECK(a.epoch(2) == b.epoch(2));
  CHECK(a.epoch(2) != a.epoch(3));
  CHECK(a.epoch(2) != c.epoch(2));
  std::vector<int> seen(50, 0);
  for (const auto& batch : a.epoch(1)) {
    CHECK(batch.size() <= 8);
    for (size_t i = 1; i < batch.size(); ++i) CHECK(lengths[batch[i - 1]] >= lengths[batch[i]]);
    for (size_t i : batch) ++seen[i];
  }
  CHECK(std::all_of(seen.begin(), seen.end(), [](int n) { return n == 1; }));
}

TEST_CASE("training: an F step gives the gating network no gradient and no optimizer step", "[training]") {
  Bench b(kMompModel);
  auto stage = b.stage();
  const StepPlan f = stage->plan(0);
  REQUIRE(f.phase == "F");
  b.step(f);
  CHECK(b.grad_sq("gating") == 0.0);
  CHECK(b.grad_sq("main", "encoder.") > 0.0);
  CHECK(b.grad_sq("main", "pose_head.experts.") > 0.0);
  // Adam moves the active groups only; the frozen one keeps its values, moments and count.
  ParamGroups& groups = *b.built.groups;
  const std::vector<float> gating_before = groups.find("gating")->values().to_host();
  const std::vector<float> main_before = groups.find("main")->values().to_host();
  Adam adam(test_device(), groups.pointers(), b.cfg.adam);
  adam.step(apply_plan(groups, f));
  CHECK(groups.find("gating")->values().to_host() == gating_before);
  CHECK(groups.find("main")->values().to_host() != main_before);
  const std::vector<float> m = groups.find("gating")->adam_m().to_host();
  CHECK(std::all_of(m.begin(), m.end(), [](float v) { return v == 0.0f; }));
  CHECK(adam.state().groups[1].name == "gating");
  CHECK(adam.state().groups[1].step == 0);
  CHECK(adam.state().groups[0].step == 1);
}

TEST_CASE("training: a G step gives the translation network and the experts no gradient", "[training]") {
  Bench b(kMompModel);
  const StepPlan g = b.stage()->plan(3);
  REQUIRE(g.phase == "G");
  StepForward f = b.step(g);
  CHECK(b.grad_sq("main") == 0.0);
  CHECK(b.grad_sq("gating") > 0.0);
  // The objective holds regression, balance and variance, not the CTC term.
  for (size_t i = 0; i < f.terms.size(); ++i) CHECK(f.in_objective[i] == (f.terms[i].first != "ctc"));
}

TEST_CASE("training: in a joint step the balance and variance terms reach the gating network only",
          "[training]") {
  Bench b(kMompModel, "  loss_weights: {ctc: 0, regression: 0}\n  max_steps: 2\n");
  StepPlan joint;
  joint.phase = "joint";
  b.step(joint);
  CHECK(b.grad_sq("main") == 0.0);  // translation, experts and the CTC head: exactly zero
  CHECK(b.grad_sq("gating") > 0.0);
}

TEST_CASE("training: unknown loss-weight names and missing keys are errors naming the key", "[training]") {
  Bench b(kPtModel, "  loss_weights: {regresion: 1}\n  max_steps: 2\n");
  Tape tape(test_device());
  StepPlan joint;
  joint.phase = "joint";
  StepForward f = forward_objective(tape, *b.built.model, joint, b.batch, b.cfg);
  CHECK_THROWS_WITH(check_loss_weights(b.cfg, f.terms),
                    Catch::Contains("tiny.yaml:") && Catch::Contains("training.loss_weights.regresion") &&
                        Catch::Contains("its terms: regression"));
  CHECK_THROWS_WITH(
      TrainingConfig::from_node(ConfigNode::load_string("t: {model_dir: x}", "t.yaml").section("t")),
      Catch::Contains("t.yaml") && Catch::Contains("max_steps"));
  CHECK_THROWS_WITH(
      TrainingConfig::from_node(
          ConfigNode::load_string("t: {model_dir: x, max_steps: 3, patiense: 2}", "t.yaml").section("t")),
      Catch::Contains("patiense"));
}

TEST_CASE("training: resume after stopping mid-cycle gives the bits of a straight run", "[training][slow]") {
  // 24 sequences at batch 8: 3 batches an epoch, so the noise statistics come in at step 3;
  // stopping after step 7 (epoch 2, the third F step of the second cycle comes next) and
  // resuming must reproduce every parameter and moment of the straight 12 steps.
  TempDir dir("resume");
  TrainResult straight = train(tiny_config(dir / "straight", kMompModel, kBcd));
  CHECK(straight.steps == 12);
  CHECK(straight.stop_reason == "max_steps");
  TrainOptions stop;
  stop.stop_at = 7;
  TrainResult first = train(tiny_config(dir / "split", kMompModel, kBcd), stop);
  CHECK(first.steps == 7);
  CHECK(first.stop_reason == "stop_at");
  CHECK(step_of(dir / "split/latest.ckpt") == 7);
  TrainOptions resume;
  resume.resume = true;
  TrainResult second = train(tiny_config(dir / "split", kMompModel, kBcd), resume);
  CHECK(second.steps == 12);
  const auto a = tensors_of(dir / "straight/12.ckpt"), b = tensors_of(dir / "split/12.ckpt");
  REQUIRE(a.size() == b.size());
  size_t moments = 0;
  for (const auto& [name, values] : a) {
    INFO(name);
    REQUIRE(b.count(name));
    CHECK(values == b.at(name));  // bit for bit
    moments += name.rfind("optim.", 0) == 0;
  }
  CHECK(moments > 0);
  SafetensorsFile fa(dir / "straight/12.ckpt"), fb(dir / "split/12.ckpt");
  auto sa = nlohmann::json::parse(fa.metadata().at("momp")),
       sb = nlohmann::json::parse(fb.metadata().at("momp"));
  CHECK(sa.at("optim") == sb.at("optim"));
  // The noise statistics are on and not trivial.
  const std::vector<float> stds = a.at("train.noise_stds");
  CHECK(*std::max_element(stds.begin(), stds.end()) > 0.0f);
  // validations.jsonl holds steps 6 and 12 once each.
  std::ifstream in(dir / "split/validations.jsonl");
  std::vector<uint64_t> steps;
  for (std::string line; std::getline(in, line);) steps.push_back(nlohmann::json::parse(line).at("step"));
  CHECK(steps == std::vector<uint64_t>{6, 12});
}

TEST_CASE("training: a group the model lacks and a model too large for the device name file and key",
          "[training][inputs]") {
  TempDir dir("groups");
  const std::string t = "  max_steps: 2\n  validation_freq: 2\n";
  CHECK_THROWS_WITH(train(tiny_config(dir / "a", kPtModel, t + "  stop_group: gating\n")),
                    Catch::Contains("tiny.yaml:") && Catch::Contains("key 'training.stop_group'") &&
                        Catch::Contains("its groups: main"));
  CHECK_THROWS_WITH(
      train(tiny_config(dir / "b", kPtModel, t + "  group_learning_rates: {gating: 0.1}\n")),
      Catch::Contains("tiny.yaml:") && Catch::Contains("key 'training.group_learning_rates.gating'"));
  // Refused before anything is allocated.
  CHECK_THROWS_WITH(
      train(tiny_config(dir / "c", kHugeModel, t)),
      Catch::Contains("key 'model': the model needs about") && Catch::Contains("for batch 8 x length"));
  // A refused model leaves no run directory (nor its lock) behind.
  CHECK(fs::is_empty(dir.path));
}

TEST_CASE("training: the run directory is refused without --resume or --overwrite", "[training]") {
  TempDir dir("rundir");
  const std::string t = "  max_steps: 2\n  validation_freq: 2\n";
  train(tiny_config(dir / "run", kPtModel, t));
  CHECK_THROWS_WITH(train(tiny_config(dir / "run", kPtModel, t)),
                    Catch::Contains("--resume") && Catch::Contains("--overwrite"));
  TrainOptions over;
  over.overwrite = true;
  CHECK(train(tiny_config(dir / "run", kPtModel, t), over).steps == 2);
  for (const char* f : {"config.yaml", "src_vocab.txt", "gloss_vocab.txt", "start_frame.txt",
                        "data_stats.json", "2.ckpt", "latest.ckpt", "best.ckpt", "validations.jsonl"})
    CHECK(fs::exists(dir / ("run/" + std::string(f))));
  // --overwrite with a model that is refused when built (an unknown group, too large for the
  // device) has not emptied the old run yet.
  auto text_of = [](const std::string& path) {
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  };
  const std::string config = text_of(dir / "run/config.yaml");
  CHECK_THROWS_WITH(train(tiny_config(dir / "run", kHugeModel, t), over),
                    Catch::Contains("the model needs about"));
  CHECK_THROWS_WITH(train(tiny_config(dir / "run", kPtModel, t + "  stop_group: gating\n"), over),
                    Catch::Contains("key 'training.stop_group'"));
  for (const char* f : {"config.yaml", "2.ckpt", "latest.ckpt", "best.ckpt", "validations.jsonl"})
    CHECK(fs::exists(dir / ("run/" + std::string(f))));
  CHECK(text_of(dir / "run/config.yaml") == config);
  CHECK(step_of(dir / "run/latest.ckpt") == 2);
  // Files momp did not write are never emptied silently.
  fs::create_directories(dir / "foreign");
  std::ofstream(dir / "foreign/notes.txt") << "mine";
  CHECK_THROWS(train(tiny_config(dir / "foreign", kPtModel, t)));
  CHECK(fs::exists(dir / "foreign/notes.txt"));
}

TEST_CASE("training: SIGINT saves a checkpoint and stops, and the run resumes from it", "[training]") {
  TempDir dir("sigint");
  const std::string t = "  max_steps: 6\n  validation_freq: 100\n";
  ::setenv("MOMP_FAULT_SIGNAL_AT", "4", 1);
  TrainResult r = train(tiny_config(dir / "run", kPtModel, t));
  ::unsetenv("MOMP_FAULT_SIGNAL_AT");
  CHECK(r.stop_reason == "SIGINT");
  CHECK(r.exit_code() == 130);
  CHECK(step_of(dir / "run/latest.ckpt") == 4);
  TrainOptions resume;
  resume.resume = true;
  CHECK(train(tiny_config(dir / "run", kPtModel, t), resume).steps == 6);
}

TEST_CASE("training: a save killed with SIGKILL leaves the previous checkpoint loadable", "[training]") {
  TempDir dir("sigkill");
  const std::string config = dir / "tiny.yaml";
  {
    ConfigNode root = tiny_config(dir / "run", kPtModel, "  max_steps: 6\n  validation_freq: 2\n");
    YAML::Emitter e;
    e << root.yaml();
    std::ofstream(config) << e.c_str();
  }
  // The second save (step 4) dies halfway through writing its data.
  const std::string cmd =
      "MOMP_FAULT_KILL_IN_SAVE=2 " + std::string(MOMP_BINARY) + " train " + config + " >/dev/null 2>&1";
  const int raw = std::system(cmd.c_str());
  // Killed by SIGKILL: reported directly when the shell exec'd momp, as 128 + 9 when it forked.
  const bool killed = WIFSIGNALED(raw) ? WTERMSIG(raw) == SIGKILL : WEXITSTATUS(raw) == 128 + SIGKILL;
  CHECK(killed);
  CHECK(step_of(dir / "run/latest.ckpt") == 2);
  CHECK_FALSE(fs::exists(dir / "run/4.ckpt"));
  auto t = tensors_of(dir / "run/latest.ckpt");
  CHECK(t.size() > 3);
  const std::string resume = std::string(MOMP_BINARY) + " train " + config + " --resume >/dev/null 2>&1";
  CHECK(std::system(resume.c_str()) == 0);
  CHECK(step_of(dir / "run/latest.ckpt") == 6);
}

TEST_CASE("training: a NaN stops training naming the step and the term, the good checkpoint stays",
          "[training]") {
  TempDir dir("nan");
  ::setenv("MOMP_FAULT_NAN", "regression:4", 1);
  try {
    train(tiny_config(dir / "run", kPtModel, "  max_steps: 9\n  validation_freq: 3\n"));
    FAIL("training went on past a NaN");
  } catch (const NonFiniteError& e) {
    CHECK_THAT(e.what(), Catch::Contains("step 4") && Catch::Contains("'regression'"));
  }
  ::unsetenv("MOMP_FAULT_NAN");
  CHECK(step_of(dir / "run/latest.ckpt") == 3);
  for (const auto& [name, values] : tensors_of(dir / "run/latest.ckpt"))
    CHECK(std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); }));
}

TEST_CASE("training: PT and PT + MDN learn with the joint stage through the same trainer",
          "[training][slow]") {
  for (const char* model : {kPtModel, kPtMdnModel}) {
    TempDir dir("pt");
    TrainResult r = train(tiny_config(dir / "run", model,
                                      "  max_steps: 30\n  validation_freq: 15\n  learning_rate: 0.003\n"
                                      "  diagnose_gradients: false\n"));
    CHECK(r.steps == 30);
    std::ifstream in(dir / "run/validations.jsonl");
    std::vector<nlohmann::json> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
    REQUIRE(lines.size() == 2);
    INFO(lines[0].dump() << "\n" << lines[1].dump());
    CHECK(std::isfinite(lines[1].at("dtw").get<double>()));
    // The training objective of steps 28-30 is below that of steps 13-15.
    auto objective = [](const nlohmann::json& line) {
      double sum = 0;
      for (const auto& kv : line.at("train").items()) sum += kv.value().get<double>();
      return sum;
    };
    CHECK(objective(lines[1]) < objective(lines[0]));
  }
}
