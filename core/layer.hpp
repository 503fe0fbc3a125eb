// Layers: a module tree whose nodes declare parameters into groups and compose differentiable
// ops in their forward. Every layer type registers itself from its own file:
//   MOMP_REGISTER_LAYER("linear", Linear);
// where Linear has `static constexpr const char* kSummary`, a nested `Options` with
// `static Options from_yaml(const ConfigNode&)` (typed, validated, check_keys) and a
// constructor `Linear(const Options&, LayerBuild&, const std::string& path)`.
// YAML `type:` picks the entry; an unknown type is a ConfigError listing the valid ones.
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/params.hpp"
#include "core/registry.hpp"

namespace momp {

/// What a layer needs while it is built: the group its parameters go to, and sizes that come
/// from the data (vocabularies, frame size), never from constants.
struct LayerBuild {
  ParamGroup* group = nullptr;
  size_t src_vocab = 0;    ///< source vocabulary incl. specials
  size_t gloss_vocab = 0;  ///< CTC vocabulary incl. blank
  size_t frame_size = 151; ///< joints + counter
  ParamGroup* gating_group = nullptr;  ///< MOMP's gating network (own lr, frozen in F steps); null: group
};

class Layer {
 public:
  explicit Layer(std::string path) : path_(std::move(path)) {}
  virtual ~Layer() = default;
  Layer(const Layer&) = delete;
  Layer& operator=(const Layer&) = delete;

  virtual std::string type() const = 0;
  /// One line of options for `momp describe`, e.g. "256 -> 151, bias".
  virtual std::string describe() const { return ""; }

  const std::string& path() const { return path_; }
  const std::vector<Param*>& own_params() const { return params_; }
  const std::vector<Layer*>& children() const { return child_ptrs_; }
  /// Parameters of this layer and all below it.
  size_t param_count() const;
  /// Depth-first visit (this layer first), with the depth below the starting layer.
  void visit(const std::function<void(const Layer&, int depth)>& fn, int depth = 0) const;

 protected:
  /// Declares `<path>.<name>` in the build's group.
  Param* param(LayerBuild& build, const std::string& name, const Shape& shape, Init init);
  /// Takes ownership of a child and returns it typed.
  template <class L>
  L* child(std::unique_ptr<L> layer) {
    L* raw = layer.get();
    child_ptrs_.push_back(raw);
    children_.push_back(std::move(layer));
    return raw;
  }
  /// "<path>.<name>" (or name at the root).
  std::string sub(const std::string& name) const { return path_.empty() ? name : path_ + "." + name; }

 private:
  std::string path_;
  std::vector<Param*> params_;
  std::vector<std::unique_ptr<Layer>> children_;
  std::vector<Layer*> child_ptrs_;
};

/// A registry entry: what the layer is and how to build it from its YAML node.
struct LayerType {
  std::string summary;
  std::function<std::unique_ptr<Layer>(const ConfigNode& node, LayerBuild& build,
                                       const std::string& path)>
      make;
};

/// Builds the layer named by `node`'s `type:` key (or `default_type` when absent).
std::unique_ptr<Layer> build_layer(const ConfigNode& node, LayerBuild& build,
                                   const std::string& path, const std::string& default_type = "");

/// build_layer, then checks the result is an L (the role's interface), naming the key if not.
template <class L>
std::unique_ptr<L> build_layer_as(const ConfigNode& node, LayerBuild& build,
                                  const std::string& path, const std::string& default_type = "") {
  std::unique_ptr<Layer> layer = build_layer(node, build, path, default_type);
  if (auto* typed = dynamic_cast<L*>(layer.get())) {
    layer.release();
    return std::unique_ptr<L>(typed);
  }
  node.fail("type", "layer type '" + layer->type() + "' cannot be used here");
}

/// The module tree with parameter counts per module and the total.
std::string describe_tree(const Layer& root);

}  // namespace momp

/// One registration line in the layer's own file.
#define MOMP_REGISTER_LAYER(name, Class)                                                      \
  MOMP_REGISTER(::momp::LayerType, name,                                                     \
                ::momp::LayerType{Class::kSummary, [](const ::momp::ConfigNode& node,          \
                                                      ::momp::LayerBuild& build,               \
                                                      const std::string& path) {               \
                                    return std::unique_ptr<::momp::Layer>(std::make_unique<Class>( \
                                        Class::Options::from_yaml(node), build, path));        \
                                  }})
