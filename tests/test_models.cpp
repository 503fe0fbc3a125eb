// Models: parameter counts against the PT and MOMP formulas (docs/model.md, PT parameter count and
// MOMP parameter count), and end-to-end gradients of a tiny
// Progressive Transformer against finite differences of its own device forward.
#include <unistd.h>

#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "core/ag_ops.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/vocabulary.hpp"
#include "tests/support/opcase.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/training_config.hpp"
#include "layers/sign_translator.hpp"
#include "layers/model.hpp"
#include "layers/sign_translator.hpp"
#include "tests/test_device.hpp"
#include "tests/test_support.hpp"

using namespace momp;
using momp::test::test_device;

namespace {

std::string pt_yaml(int d, int ff, int heads, int layers) {
  std::string stack = "    num_layers: " + std::to_string(layers) +
                      "\n    num_heads: " + std::to_string(heads) +
                      "\n    hidden_size: " + std::to_string(d) + "\n    ff_size: " + std::to_string(ff) +
                      "\n    dropout: 0.0\n";
  return "model:\n  type: progressive_transformer\n  encoder:\n    type: transformer_encoder\n" + stack +
         "  decoder:\n    type: transformer_decoder\n" + stack;
}

// docs/model.md, PT parameter count: attention 4(d^2+d), FF 2df+f+d, LN 2d; encoder layer = attn + FF + 2 LN,
// decoder layer = 2 attn + FF + 3 LN, a final LN per stack, target Linear 151d+d, output 151d, V d.
size_t pt_formula(size_t v, size_t d, size_t f, size_t layers) {
  size_t attn = 4 * (d * d + d), ff = 2 * d * f + f + d, ln = 2 * d;
  size_t enc = layers * (attn + ff + 2 * ln) + ln, dec = layers * (2 * attn + ff + 3 * ln) + ln;
  return enc + dec + (151 * d + d) + 151 * d + v * d;
}

}  // namespace

TEST_CASE("the PT parameter count equals the PT formula (docs/model.md, 15,427,584)", "[models]") {
  auto root = ConfigNode::load_string(pt_yaml(512, 2048, 4, 2), "pt.yaml");
  BuiltModel built = build_model(root.section("model"), {1089, 0, 151});
  Model* model = built.model.get();
  ParamGroup& group = built.groups->get("main");
  CHECK(pt_formula(1089, 512, 2048, 2) == 15427584);
  CHECK(model->param_count() == 15427584);
  CHECK(group.count() == 15427584);
  CHECK(describe_tree(*model).find("15427584") != std::string::npos);
}

TEST_CASE("a tiny PT's gradients match finite differences of its forward", "[models][grad]") {
  Device& d = test_device();
  auto root = ConfigNode::load_string(pt_yaml(8, 12, 2, 1), "tiny.yaml");
  BuiltModel built = build_model(root.section("model"), {9, 0, 151}, &d, 3);
  Model* model = built.model.get();
  ParamGroup& group = built.groups->get("main");

  const size_t B = 2, S = 4, T = 5;
  HostRng rng(17);
  ModelBatch batch;
  batch.src = Tensor::from_host_i32(d, {B, S}, {4, 5, 6, 3, 7, 8, 3, 1});  // second: 3 tokens + pad
  batch.src_lengths = Tensor::from_host_i32(d, {B}, {4, 3});
  batch.trg_input = Tensor::from_host(d, {B, T, 151}, rng.uniform_vector(B * T * 151, -0.5, 0.5));
  batch.trg_lengths = Tensor::from_host_i32(d, {B}, {5, 3});
  Tensor weights = Tensor::from_host(d, {B, T, 151}, rng.uniform_vector(B * T * 151));

  auto loss_of = [&](Tape& tape) {
    Var out = model->forward(tape, batch, {}).get("frames");
    return sum_all(tape, mul(tape, out, Var::constant(weights)));
  };
  Tape tape(d);
  tape.set_training(false);  // no dropout: the function is deterministic
  group.zero_grad();
  Var loss = loss_of(tape);
  tape.backward(loss);
  std::vector<float> grads = group.grads().to_host();
  std::vector<float> values = group.values().to_host();

  // Every parameter tensor gets some gradient (the padding row of the table excepted).
  for (const auto& p : group.params()) {
    double norm = 0;
    for (size_t i = 0; i < shape_numel(p->shape); ++i) norm += std::fabs(grads[p->offset + i]);
    INFO(p->name);
    CHECK(norm > 0);
  }
  // Central differences of the float device forward at spread-out coordinates. eps 2e-3 keeps
  // the feed-forward ReLUs from crossing their kinks (1e-2 did, giving 10% errors) while the
  // float loss still resolves the difference to about 1e-3.
  Tape eval(d);
  eval.set_training(false);
  eval.set_recording(false);
  size_t checked = 0;
  for (size_t i = 0; i < group.size(); i += 53) {
    if (grads[i] == 0.0f) continue;
    float orig = values[i];
    auto at = [&](float v) {
      values[i] = v;
      group.values().copy_from_host(values);
      return (double)loss_of(eval).value().to_host()[0];
    };
    const float eps = 2e-3f;
    double numeric = (at(orig + eps) - at(orig - eps)) / (2.0 * eps);
    at(orig);
    INFO("parameter element " << i << ": analytic " << grads[i] << ", numeric " << numeric);
    CHECK(std::fabs(numeric - grads[i]) <= 2e-2 * std::fabs(numeric) + 2e-3);
    ++checked;
  }
  CHECK(checked > 20);
}

namespace {
// docs/model.md, MOMP parameter count: the translation network is PT without its output Linear; the CTC head
// is Linear(d -> G); each mixture network is input Linear, L layers, final LN, output Linear.
size_t momp_formula(size_t v, size_t g, size_t d, size_t f, size_t k, size_t h, size_t layers, size_t hf) {
  size_t translation = pt_formula(v, d, f, 2) - 151 * d;
  auto net = [&](size_t out) {
    return (d * h + h) + layers * (2 * 2 * h + 4 * (h * h + h) + 2 * h * hf + hf + h) + 2 * h +
           (h * out + out);
  };
  return translation + (d * g + g) + k * net(151) + net(k);
}
}  // namespace

TEST_CASE("the paper's MOMP T2P config has the count the MOMP formula predicts (docs/model.md, 7.72M)",
          "[models]") {
  auto root = ConfigNode::load_file(std::string(MOMP_SOURCE_DIR) + "/configs/momp_t2p.yaml");
  BuiltModel built = build_model(root.section("model"), {2892, 1088, 151});
  Model* model = built.model.get();
  ParamGroup& main = built.groups->get("main");
  ParamGroup& gating = built.groups->get("gating");
  const size_t expected = momp_formula(2892, 1088, 256, 512, 8, 128, 2, 512);
  CHECK(expected == 7719808);
  CHECK(model->param_count() == expected);
  CHECK(main.count() + gating.count() == expected);
  CHECK(gating.count() == 430728);  // docs/model.md, MOMP parameter count: GN 0.431M
  CHECK(built.groups->all().size() == 2);
}

TEST_CASE("momp describe prints the total the formula gives for the real vocabularies", "[models][cli]") {
  MOMP_REQUIRE_SHARED_DATA(shared);
  // The shared PHOENIX14T train split has no skeletons for the length filter a built vocabulary
  // needs, so its vocabularies go in as files (describe then reads no corpus at all): 2888
  // words + 4 specials, 1086 cleaned glosses + 3.
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("momp_test_describe_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string src_vocab = (dir / "src_vocab.txt").string(),
                    gloss_vocab = (dir / "gloss_vocab.txt").string();
  Vocabulary::build(Vocabulary::Kind::source, read_lines(shared + "/phoenix14t/train.text", false))
      .save(src_vocab);
  Vocabulary::build(Vocabulary::Kind::gloss, read_lines(shared + "/phoenix14t/train.gloss", true))
      .save(gloss_vocab);
  const momp::test::RunResult r =
      momp::test::run_command(std::string(MOMP_BINARY) + " describe " + MOMP_SOURCE_DIR +
                              "/configs/momp_t2p.yaml --set data.src_vocab=" + src_vocab +
                              " --set data.gloss_vocab=" + gloss_vocab + " 2>&1");
  fs::remove_all(dir);
  const std::string& out = r.output;
  CHECK(r.status == 0);
  INFO(out);
  CHECK(out.find("vocabularies: source 2892, gloss 1089") != std::string::npos);
  const size_t expected = momp_formula(2892, 1089, 256, 512, 8, 128, 2, 512);
  CHECK(out.find("total parameters") != std::string::npos);
  CHECK(out.find(std::to_string(expected)) != std::string::npos);
}

TEST_CASE(
    "every shipped config with a model: section builds (build_model or build_translator), its "
    "training: fits",
    "[models]") {
  namespace fs = std::filesystem;
  size_t built_models = 0, trained = 0;
  for (const auto& entry : fs::directory_iterator(std::string(MOMP_SOURCE_DIR) + "/configs")) {
    if (entry.path().extension() != ".yaml") continue;
    INFO(entry.path().string());
    ConfigNode root = ConfigNode::load_file(entry.path().string());
    if (!root.has("model")) continue;
    std::unique_ptr<ParamGroups> group_set;
    MixtureRun run;
    if (is_translator(root.section("model"))) {
      BuiltTranslator b = build_translator(root.section("model"), {2892, 1089, 150});
      CHECK(b.model->param_count() == b.groups->count());
      group_set = std::move(b.groups);
    } else {
      BuiltModel b = build_model(root.section("model"), {2892, 1089, 151});
      CHECK(b.model->param_count() == b.groups->count());
      run = b.model->default_run();
      group_set = std::move(b.groups);
    }
    ParamGroups* groups_of = group_set.get();
    ++built_models;
    // Its training: section reads, names groups the model has and a stage that fits it.
    if (!root.has("training")) continue;
    TrainingConfig t = TrainingConfig::from_config(root);
    std::vector<std::string> groups;
    for (const auto& g : groups_of->all()) groups.push_back(g->name());
    for (const auto& kv : t.group_learning_rates) CHECK(groups_of->find(kv.first));
    CHECK(groups_of->find(t.stop_group));
    StageContext ctx;
    ctx.max_steps = t.max_steps;
    ctx.default_run = run;
    ctx.groups = groups;
    CHECK(build_stage(t.stage, ctx));
    ++trained;
  }
  CHECK(built_models >= 7);
  CHECK(trained >= 8);
}
