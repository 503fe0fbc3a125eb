// Malformed inputs (issue 14): every config value in its documented range, each error naming
// the file, line and key (core/config.hpp, the range-checked getters); the examples as
// regression tests.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/config.hpp"
#include "core/source_dir.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/training_config.hpp"
#include "layers/model.hpp"
#include "tests/fuzz/fuzz_targets.hpp"
#include "tests/test_device.hpp"

using namespace momp;

namespace {

/// A small MOMP model; `extra` is YAML spliced in at the model: level (replacing nothing).
const char* kMompModel =
    "model:\n"
    "  type: momp\n"
    "  gaussian_noise: true\n"
    "  noise_rate: 5\n"
    "  encoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 16}\n"
    "  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 16}\n"
    "  pose_head:\n"
    "    type: motion_primitives\n"
    "    num_experts: 2\n"
    "    expert: {type: causal_transformer, hidden_size: 8, num_layers: 1, num_heads: 2, ff_size: 8}\n"
    "    gating: {type: causal_transformer, hidden_size: 8, num_layers: 1, num_heads: 2, ff_size: 8}\n";

/// The message of the ConfigError that building kMompModel with `--set` overrides gives, or
/// "" when it builds.
std::string model_error(const std::vector<std::string>& sets) {
  ConfigNode root = ConfigNode::load_string(kMompModel, "m.yaml");
  for (const auto& s : sets) root.apply_override(s);
  try {
    build_model(root.section("model"), {11, 7, 151});
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string training_error(const std::string& yaml) {
  try {
    TrainingConfig::from_config(ConfigNode::load_string(yaml, "t.yaml"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("inputs: the range-checked getters take what is in range and name file, line and key",
          "[inputs][config]") {
  ConfigNode n = ConfigNode::load_string(
                     "s:\n  a: 3\n  zero: 0\n  neg: -1\n  big: 4294967296\n  half: 0.5\n  one: 1\n"
                     "  nan: .nan\n  inf: .inf\n  word: two\n  list: [1]\n  huge: 1e39\n",
                     "g.yaml")
                     .section("s");
  CHECK(n.get_size("a", 7) == 3);
  CHECK(n.get_size("absent", 7) == 7);
  CHECK(n.get_size("zero", 7, 0) == 0);
  CHECK_THROWS_WITH(n.get_size("zero", 7), Catch::Contains("g.yaml:3: key 's.zero': expected an integer in "
                                                           "[1, 1048576], got '0'"));
  CHECK_THROWS_WITH(n.get_size("neg", 7),
                    Catch::Contains("g.yaml:4: key 's.neg'") && Catch::Contains("'-1'"));
  CHECK_THROWS_WITH(n.get_size("big", 7),
                    Catch::Contains("g.yaml:5: key 's.big'") && Catch::Contains("4294967296"));
  CHECK_THROWS_WITH(n.get_size("half", 7),
                    Catch::Contains("g.yaml:6") && Catch::Contains("expected an integer"));
  CHECK_THROWS_WITH(n.get_size("word", 7), Catch::Contains("g.yaml:10") && Catch::Contains("got 'two'"));
  CHECK_THROWS_WITH(n.get_size("list", 7),
                    Catch::Contains("g.yaml:11") && Catch::Contains("expected an integer"));
  CHECK_THROWS_WITH(n.require_size("absent"), Catch::Contains("key 's.absent': required key is missing"));
  CHECK(n.get_integer("neg", 0, -1, 5) == -1);
  CHECK_THROWS_WITH(n.get_integer("a", 0, -1, 2), Catch::Contains("expected an integer in [-1, 2], got '3'"));

  CHECK(n.get_probability("half", 0) == 0.5);
  CHECK(n.get_probability("one", 0) == 1.0);
  CHECK_THROWS_WITH(n.get_probability("a", 0), Catch::Contains("g.yaml:2") && Catch::Contains("[0, 1]"));
  CHECK_THROWS_WITH(n.get_probability("nan", 0),
                    Catch::Contains("g.yaml:8") && Catch::Contains("got '.nan'"));
  CHECK(n.get_dropout("half", 0) == 0.5f);
  CHECK_THROWS_WITH(n.get_dropout("one", 0), Catch::Contains("g.yaml:7") && Catch::Contains("[0, 1)"));
  CHECK(n.get_weight("zero", 1) == 0.0);
  CHECK(n.get_weight("big", 1) == 4294967296.0);
  CHECK_THROWS_WITH(n.get_weight("neg", 1), Catch::Contains("g.yaml:4") && Catch::Contains("got '-1'"));
  CHECK_THROWS_WITH(n.get_weight("inf", 1), Catch::Contains("g.yaml:9") && Catch::Contains("finite"));
  CHECK_THROWS_WITH(n.get_weight("huge", 1), Catch::Contains("g.yaml:12") && Catch::Contains("1e39"));
  CHECK(n.get_positive("half", 1) == 0.5);
  CHECK_THROWS_WITH(n.get_positive("zero", 1), Catch::Contains("g.yaml:3") && Catch::Contains("> 0"));
  CHECK(n.get_number("neg", 0, -2, 2) == -1.0);
  CHECK_THROWS_WITH(n.get_number("word", 0, -2, 2),
                    Catch::Contains("g.yaml:10") && Catch::Contains("got 'two'"));
}

TEST_CASE("inputs: model options out of range fail with file, line and key (issue 14's examples)",
          "[inputs][config]") {
  REQUIRE(model_error({}).empty());
  CHECK_THAT(model_error({"model.encoder.ff_size=0"}),
             Catch::Contains("key 'model.encoder.ff_size': expected an integer in [1, 1048576], got '0'"));
  CHECK_THAT(model_error({"model.encoder.dropout=.nan"}),
             Catch::Contains("key 'model.encoder.dropout'") && Catch::Contains("got '.nan'"));
  CHECK_THAT(model_error({"model.decoder.dropout=1"}),
             Catch::Contains("key 'model.decoder.dropout'") && Catch::Contains("[0, 1)"));
  CHECK_THAT(model_error({"model.noise_rate=.inf"}),
             Catch::Contains("m.yaml:4: key 'model.noise_rate'") && Catch::Contains("got '.inf'"));
  CHECK_THAT(model_error({"model.noise_rate=-1"}), Catch::Contains("key 'model.noise_rate'"));
  // std::bad_alloc before: a vector of 10^12 flags.
  CHECK_THAT(
      model_error({"model.pose_head.num_experts=1000000000000"}),
      Catch::Contains("m.yaml:9: key 'model.pose_head.num_experts': expected an integer in [1, 1024]"));
  // Ran for minutes before; now beyond the bound of 256 layers.
  CHECK_THAT(model_error({"model.encoder.num_layers=10000"}),
             Catch::Contains("key 'model.encoder.num_layers': expected an integer in [1, 256], got '10000'"));
  // The parameter count overflowed size_t before.
  CHECK_THAT(model_error({"model.encoder.hidden_size=4294967296"}),
             Catch::Contains("key 'model.encoder.hidden_size'") && Catch::Contains("4294967296"));
  CHECK_THAT(model_error({"model.pose_head.epsilon=-0.1"}), Catch::Contains("key 'model.pose_head.epsilon'"));
  CHECK_THAT(model_error({"model.pose_head.expert.max_len=0"}),
             Catch::Contains("key 'model.pose_head.expert.max_len'"));
  CHECK_THAT(model_error({"model.encoder.embeddings={dropout: 2}"}),
             Catch::Contains("key 'model.encoder.embeddings.dropout'"));
  CHECK_THAT(model_error({"model.pose_head={type: mdn, num_components: 0}"}),
             Catch::Contains("key 'model.pose_head.num_components'"));
  CHECK_THAT(model_error({"model.pose_head={type: mdn, var_floor: .nan}"}),
             Catch::Contains("key 'model.pose_head.var_floor'"));
  CHECK_THAT(model_error({"model.pose_head.expert={type: mlp, hidden_size: -3}"}),
             Catch::Contains("key 'model.pose_head.expert.hidden_size'"));
}

TEST_CASE("inputs: training options out of range fail with file, line and key", "[inputs][config]") {
  const std::string ok = "training:\n  model_dir: r\n  max_steps: 10\n";
  REQUIRE(training_error(ok).empty());
  CHECK_THAT(training_error(ok + "  loss_weights: {ctc: -1}\n"),
             Catch::Contains("t.yaml:4: key 'training.loss_weights.ctc'") && Catch::Contains("got '-1'"));
  CHECK_THAT(training_error(ok + "  loss_weights: {regression: .nan}\n"),
             Catch::Contains("key 'training.loss_weights.regression'") && Catch::Contains("finite"));
  CHECK_THAT(training_error(ok + "  learning_rate: 0\n"), Catch::Contains("key 'training.learning_rate'"));
  CHECK_THAT(training_error(ok + "  group_learning_rates: {gating: .inf}\n"),
             Catch::Contains("key 'training.group_learning_rates.gating'"));
  CHECK_THAT(training_error(ok + "  batch_size: 0\n"), Catch::Contains("key 'training.batch_size'"));
  CHECK_THAT(training_error(ok + "  random_seed: -1\n"), Catch::Contains("key 'training.random_seed'"));
  CHECK_THAT(training_error(ok + "  decrease_factor: 1\n"),
             Catch::Contains("key 'training.decrease_factor'"));
  CHECK_THAT(training_error("training:\n  model_dir: r\n  max_steps: 0\n"),
             Catch::Contains("t.yaml:3: key 'training.max_steps'"));
  CHECK_THAT(training_error("training:\n  model_dir: r\n"),
             Catch::Contains("key 'training.max_steps': required"));

  StageContext context;
  context.max_steps = 10;
  context.groups = {"main", "gating"};
  auto stage_error = [&](const std::string& yaml) {
    try {
      build_stage(ConfigNode::load_string(yaml, "s.yaml").section("stage"), context);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  REQUIRE(stage_error("stage: {type: bcd}").empty());
  CHECK_THAT(stage_error("stage: {type: bcd, eps_start: .nan}"), Catch::Contains("key 'stage.eps_start'"));
  CHECK_THAT(stage_error("stage: {type: bcd, eps_steps: -1}"), Catch::Contains("key 'stage.eps_steps'"));
  CHECK_THAT(stage_error("stage: {type: bcd, f_per_g: 0}"), Catch::Contains("key 'stage.f_per_g'"));
  CHECK_THAT(stage_error("stage: {type: joint, epsilon: -0.5}"), Catch::Contains("key 'stage.epsilon'"));
}

TEST_CASE("inputs: a model too large for the device is refused before anything is allocated, with its size",
          "[inputs][models]") {
  Device& d = momp::test::test_device();
  ConfigNode root = ConfigNode::load_string(kMompModel, "m.yaml");
  // Parameters alone: 2 x 2^16-wide stacks are about 2^38 floats, 16 bytes each with the
  // gradients and Adam moments, far beyond any device.
  root.apply_override("model.encoder.hidden_size=65536");
  root.apply_override("model.decoder.hidden_size=65536");
  const DeviceCounters before = d.counters();
  CHECK_THROWS_WITH(build_model(root.section("model"), {11, 7, 151, 16, 100}, &d, 1),
                    Catch::Contains("m.yaml:2: key 'model': the model needs about") &&
                        Catch::Contains("GiB (parameters") &&
                        Catch::Contains("of device memory, more than the") && Catch::Contains(d.info().name));
  CHECK(counters_since(d.counters(), before).buffer_allocations == 0);
  CHECK(counters_since(d.counters(), before).bytes_to_device == 0);

  // Activations alone: a small model on a huge batch of long sequences (attention's scores).
  ConfigNode small = ConfigNode::load_string(kMompModel, "m.yaml");
  CHECK_THROWS_WITH(build_model(small.section("model"), {11, 7, 151, 65536, 1u << 20}, &d, 1),
                    Catch::Contains("activations") && Catch::Contains("batch 65536 x length 1048576"));
  CHECK(counters_since(d.counters(), before).buffer_allocations == 0);

  // What fits is built, and the estimate is what describe prints: 16 bytes a parameter float.
  BuiltModel built = build_model(small.section("model"), {11, 7, 151, 4, 20}, &d, 1);
  double floats = 0;
  for (const auto& g : built.groups->all()) floats += (double)g->size();
  CHECK(built.memory.parameter_bytes == 16.0 * floats);
  CHECK(built.memory.activation_bytes > 0.0);
  CHECK(built.memory.describe().find("for batch 4 x length 20") != std::string::npos);
  BuiltModel no_shape = build_model(small.section("model"), {11, 7, 151});
  CHECK(no_shape.memory.activation_bytes == 0.0);
}

TEST_CASE("inputs: every fuzz seed and every input that broke something passes its fuzz target",
          "[inputs][fuzz]") {
  namespace fs = std::filesystem;
  using Target = std::string (*)(const uint8_t*, size_t);
  const std::string source = source_dir(), fuzz = source + "/tests/fuzz/corpus/";
  const std::vector<std::pair<Target, std::vector<std::string>>> targets = {
      {fuzz::config, {source + "/configs", fuzz + "config"}},
      {fuzz::pt_files, {fuzz + "pt_files"}},
      {fuzz::score, {fuzz + "score"}}};
  size_t inputs = 0;
  for (const auto& [target, dirs] : targets)
    for (const std::string& dir : dirs)
      for (const auto& entry : fs::directory_iterator(dir)) {
        std::ifstream in(entry.path(), std::ios::binary);
        std::stringstream bytes;
        bytes << in.rdbuf();
        const std::string b = bytes.str();
        INFO(entry.path().string());
        CHECK(target(reinterpret_cast<const uint8_t*>(b.data()), b.size()) == "");
        ++inputs;
      }
  CHECK(inputs >= 30);
}
