// The layer registry: a layer defined outside layers/ registers and builds from YAML, and bad
// configs give ConfigErrors naming file, line, key and the valid choices. This file is also the
// recipe docs/layers.md points to for adding a layer.
#include <catch2/catch.hpp>

#include "core/layer.hpp"

using namespace momp;

namespace {

// A minimal layer: y = x * w + b over the last dimension of width `size`.
class TestAffine : public Layer {
 public:
  static constexpr const char* kSummary = "test-only elementwise affine layer";
  struct Options {
    int size = 0;
    bool bias = true;
    static Options from_yaml(const ConfigNode& node) {
      node.check_keys({"type", "size", "bias"});
      Options o;
      o.size = node.require<int>("size");
      o.bias = node.get<bool>("bias", true);
      if (o.size <= 0) node.fail("size", "must be positive, got " + std::to_string(o.size));
      return o;
    }
  };
  TestAffine(const Options& o, LayerBuild& build, const std::string& path) : Layer(path), options_(o) {
    w_ = param(build, "weight", {(size_t)o.size}, Init::ones);
    if (o.bias) b_ = param(build, "bias", {(size_t)o.size}, Init::zeros);
  }
  std::string type() const override { return "test_affine"; }
  std::string describe() const override { return "size " + std::to_string(options_.size); }

 private:
  Options options_;
  Param* w_ = nullptr;
  Param* b_ = nullptr;
};

MOMP_REGISTER_LAYER("test_affine", TestAffine);

}  // namespace

TEST_CASE("a layer registered outside layers/ builds from YAML", "[layers][registry]") {
  ConfigNode root = ConfigNode::load_string("model:\n  head:\n    type: test_affine\n    size: 5\n", "m.yaml");
  ParamGroup group("main");
  LayerBuild build{&group};
  auto layer = build_layer(root.section("model").child("head"), build, "head");
  CHECK(layer->type() == "test_affine");
  CHECK(layer->param_count() == 10);
  CHECK(group.params().size() == 2);
  CHECK(group.params()[0]->name == "head.weight");
  CHECK(describe_tree(*layer).find("total parameters") != std::string::npos);
  CHECK(Registry<LayerType>::instance().contains("test_affine"));
}

TEST_CASE("bad layer configs name file, line, key and the valid choices", "[layers][registry]") {
  ParamGroup group("main");
  LayerBuild build{&group};
  auto node = [](const std::string& text) { return ConfigNode::load_string(text, "bad.yaml").child("head"); };
  CHECK_THROWS_WITH(build_layer(node("head:\n  type: no_such_layer\n"), build, "head"),
                    Catch::Contains("bad.yaml:2: key 'head.type': unknown layer type 'no_such_layer'; valid types:") &&
                        Catch::Contains("test_affine"));
  CHECK_THROWS_WITH(build_layer(node("head:\n  type: test_affine\n  size: 4\n  sise: 3\n"), build, "head"),
                    Catch::Contains("bad.yaml:4: key 'head.sise': unknown key; valid keys here: type, size, bias"));
  CHECK_THROWS_WITH(build_layer(node("head:\n  type: test_affine\n  size: four\n"), build, "head"),
                    Catch::Contains("bad.yaml:3: key 'head.size': expected an integer, got 'four'"));
  CHECK_THROWS_WITH(build_layer(node("head:\n  type: test_affine\n"), build, "head"),
                    Catch::Contains("key 'head.size': required key is missing"));
  CHECK_THROWS_WITH(build_layer(node("head:\n  type: test_affine\n  size: -2\n"), build, "head"),
                    Catch::Contains("key 'head.size': must be positive"));
  CHECK_THROWS_WITH(build_layer(node("head:\n  size: 2\n"), build, "head"),
                    Catch::Contains("key 'head.type': required key is missing"));
}

TEST_CASE("the registry holds exactly the layer types the docs list", "[layers][registry]") {
  // docs/layers.md and the configs name these; a new layer adds itself here on purpose.
  const std::vector<std::string> expected = {
      "feed_forward",        "layer_norm",     "linear",          "momp",
      "motion_primitives",   "multi_head_attention", "positional_encoding",
      "progressive_transformer", "test_affine", "token_embedding",
      "transformer_decoder", "transformer_encoder"};
  CHECK(Registry<LayerType>::instance().names() == expected);
}
