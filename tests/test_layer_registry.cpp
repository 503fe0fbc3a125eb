// The layer registry: a part defined outside layers/ registers under its role and builds from
// YAML, every part of a model is chosen by its `type:` (MLP experts, an MDN pose head), and bad
// configs give ConfigErrors naming file, line, key and the valid choices of the role. This file is also the
// recipe docs/layers.md points to for adding a layer.
#include <catch2/catch.hpp>

#include <algorithm>

#include "core/layer.hpp"
#include "layers/model.hpp"
#include "layers/roles.hpp"

using namespace momp;

namespace {

// A minimal auxiliary head: y = x * w + b over the last dimension of width `size`.
class TestAffine : public AuxHead {
 public:
  static constexpr const char* kSummary = "test-only elementwise affine layer";
  struct Options {
    int size = 0;
    bool bias = true;
    static Options from_yaml(const ConfigNode& node) {
      node.check_keys({"type", "size", "bias"});
      Options o;
      o.size = (int)node.require_size("size");
      o.bias = node.get<bool>("bias", true);
      return o;
    }
  };
  TestAffine(const Options& o, const Args&, LayerBuild& build, const std::string& path)
      : AuxHead(path), options_(o) {
    w_ = param(build, "weight", {(size_t)o.size}, Init::ones);
    if (o.bias) b_ = param(build, "bias", {(size_t)o.size}, Init::zeros);
  }
  std::string type() const override { return "test_affine"; }
  std::string describe() const override { return "size " + std::to_string(options_.size); }
  void forward(Tape&, const Var&, const Tensor&, Outputs&) override {}
  void losses(Tape&, const Outputs&, const LossTargets&, LossTerms&) override {}

 private:
  Options options_;
  Param* w_ = nullptr;
  Param* b_ = nullptr;
};

MOMP_REGISTER_LAYER(AuxHead, "test_affine", TestAffine);

ConfigNode yaml_node(const std::string& text) {
  return ConfigNode::load_string(text, "bad.yaml").child("head");
}

std::string tiny_model(const std::string& type, const std::string& extra) {
  const std::string stack = "    num_layers: 1\n    num_heads: 2\n    hidden_size: 8\n    ff_size: 12\n";
  return "model:\n  type: " + type + "\n  encoder:\n" + stack + "  decoder:\n" + stack + extra;
}

BuiltModel build_tiny(const std::string& yaml) {
  return build_model(ConfigNode::load_string(yaml, "m.yaml").section("model"), {11, 7, 151});
}

}  // namespace

TEST_CASE("a part registered outside layers/ builds from YAML under its role", "[layers][registry]") {
  ConfigNode root =
      ConfigNode::load_string("model:\n  head:\n    type: test_affine\n    size: 5\n", "m.yaml");
  ParamGroups groups;
  LayerBuild build{&groups, &groups.get("main")};
  auto layer = build_layer_as<AuxHead>(root.section("model").child("head"), {5}, build, "head");
  CHECK(layer->type() == "test_affine");
  CHECK(layer->param_count() == 10);
  CHECK(groups.get("main").params().size() == 2);
  CHECK(groups.get("main").params()[0]->name == "head.weight");
  CHECK(describe_tree(*layer).find("total parameters") != std::string::npos);
  CHECK(Registry<LayerFactory<AuxHead>>::instance().contains("test_affine"));
  // The whole model: the part in the aux_head slot, its parameters in the model's groups.
  BuiltModel m =
      build_tiny(tiny_model("progressive_transformer", "  aux_head:\n    type: test_affine\n    size: 8\n"));
  CHECK(describe_tree(*m.model).find("aux_head (test_affine)") != std::string::npos);
}

TEST_CASE("bad layer configs name file, line, key and the valid choices", "[layers][registry]") {
  ParamGroups groups;
  LayerBuild build{&groups, &groups.get("main")};
  auto build_head = [&](const std::string& text) {
    return build_layer_as<AuxHead>(yaml_node(text), {4}, build, "head");
  };
  CHECK_THROWS_WITH(
      build_head("head:\n  type: no_such_layer\n"),
      Catch::Contains(
          "bad.yaml:2: key 'head.type': unknown aux_head type 'no_such_layer'; valid aux_head types:") &&
          Catch::Contains("ctc, test_affine"));
  CHECK_THROWS_WITH(
      build_head("head:\n  type: test_affine\n  size: 4\n  sise: 3\n"),
      Catch::Contains("bad.yaml:4: key 'head.sise': unknown key; valid keys here: type, size, bias"));
  CHECK_THROWS_WITH(
      build_head("head:\n  type: test_affine\n  size: four\n"),
      Catch::Contains("bad.yaml:3: key 'head.size': expected an integer in [1, 1048576], got 'four'"));
  CHECK_THROWS_WITH(build_head("head:\n  type: test_affine\n"),
                    Catch::Contains("key 'head.size': required key is missing"));
  CHECK_THROWS_WITH(build_head("head:\n  type: test_affine\n  size: -2\n"),
                    Catch::Contains("key 'head.size': expected an integer in [1, 1048576], got '-2'"));
  CHECK_THROWS_WITH(build_head("head:\n  size: 2\n"),
                    Catch::Contains("key 'head.type': required key is missing"));
  CHECK_THROWS_WITH(build_head("head: [1, 2]\n"),
                    Catch::Contains("bad.yaml:1: key 'head': expected a aux_head section"));
}

TEST_CASE("every part of a model is chosen by its type: MLP experts, an MDN pose head",
          "[layers][registry][models]") {
  const std::string mlp =
      "  pose_head:\n    num_experts: 3\n    expert:\n      type: mlp\n      hidden_size: 6\n";
  BuiltModel m = build_tiny(tiny_model("momp", mlp));
  const std::string tree = describe_tree(*m.model);
  INFO(tree);
  CHECK(tree.find("pose_head (motion_primitives)") != std::string::npos);
  CHECK(tree.find("experts (mlp)") != std::string::npos);
  CHECK(tree.find("gating (causal_transformer)") != std::string::npos);
  CHECK(tree.find("aux_head (ctc)") != std::string::npos);
  CHECK(tree.find("3 x (8 -> 6 ReLU -> 151)") != std::string::npos);
  // 3 experts: [3, 6, 8] + [3, 6] + [3, 151, 6] + [3, 151].
  CHECK(m.model->children().back()->children().front()->param_count() == 3 * (6 * 8 + 6 + 151 * 6 + 151));
  CHECK(m.groups->find("gating") != nullptr);

  BuiltModel mdn = build_tiny(
      tiny_model("progressive_transformer", "  pose_head:\n    type: mdn\n    num_components: 4\n"));
  const std::string mdn_tree = describe_tree(*mdn.model);
  INFO(mdn_tree);
  CHECK(mdn_tree.find("pose_head (mdn)") != std::string::npos);
  // logits [4, 8] + [4], mean and log_var [600, 8] + [600] each, counter [1, 8] + [1].
  CHECK(mdn.model->children().back()->param_count() == (4 * 8 + 4) + 2 * (600 * 8 + 600) + (8 + 1));
  CHECK(mdn.groups->count() == mdn.model->param_count());
}

TEST_CASE("a part of the wrong role or an unknown type is refused with the role's choices",
          "[layers][registry][models]") {
  CHECK_THROWS_WITH(build_tiny(tiny_model("momp", "  pose_head:\n    type: nonsense\n")),
                    Catch::Contains("m.yaml:") &&
                        Catch::Contains("key 'model.pose_head.type': unknown pose_head type 'nonsense'") &&
                        Catch::Contains("valid pose_head types: linear, mdn, motion_primitives"));
  std::string enc_as_dec = tiny_model("progressive_transformer", "");
  enc_as_dec.replace(enc_as_dec.find("  encoder:\n"), 11, "  encoder:\n    type: transformer_decoder\n");
  CHECK_THROWS_WITH(
      build_tiny(enc_as_dec),
      Catch::Contains(
          "m.yaml:4: key 'model.encoder.type': 'transformer_decoder' is a decoder type and cannot be "
          "the encoder here; valid encoder types: transformer_encoder"));
  CHECK_THROWS_WITH(
      build_tiny(tiny_model("momp", "  pose_head:\n    expert:\n      type: linear\n")),
      Catch::Contains("key 'model.pose_head.expert.type': 'linear' is a pose_head type and cannot be the "
                      "mixture_network here; valid mixture_network types: causal_transformer, mlp"));
  CHECK_THROWS_WITH(
      build_tiny(tiny_model("nonsense", "")),
      Catch::Contains("key 'model.type': unknown model type 'nonsense'; valid model types: momp, pose_model, "
                      "progressive_transformer"));
  CHECK_THROWS_WITH(build_tiny(tiny_model("pose_model", "")),
                    Catch::Contains("key 'model.pose_head': required for model type 'pose_model'"));
  CHECK_THROWS_WITH(build_tiny(tiny_model("momp", "  mixture:\n    num_experts: 3\n")),
                    Catch::Contains("key 'model.mixture': unknown key"));
}

TEST_CASE("the registry holds exactly the layer types the docs list, per role", "[layers][registry]") {
  // docs/layers.md lists these; a new part adds itself here on purpose.
  std::vector<std::string> got;
  for (const auto& [type, role] : layer_type_roles()) got.push_back(role + ":" + type);
  std::sort(got.begin(), got.end());
  const std::vector<std::string> expected = {"aux_head:ctc",
                                             "aux_head:test_affine",
                                             "decoder:transformer_decoder",
                                             "encoder:transformer_encoder",
                                             "mixture_network:causal_transformer",
                                             "mixture_network:mlp",
                                             "model:momp",
                                             "model:pose_model",
                                             "model:progressive_transformer",
                                             "pose_head:linear",
                                             "pose_head:mdn",
                                             "pose_head:motion_primitives",
                                             "translator:sign_language_transformer"};
  CHECK(got == expected);
}
