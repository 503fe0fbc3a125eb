// Layers: a module tree whose nodes declare parameters into named groups and compose
// differentiable ops in their forward. Every swappable part of a model plays a role (an
// interface in layers/roles.hpp: encoder, decoder, pose head, ...); each layer type registers
// under its role from its own file:
//   MOMP_REGISTER_LAYER(PoseHead, "linear", LinearPoseHead);
// where the class has `static constexpr const char* kSummary`, a nested `Options` with
// `static Options from_yaml(const ConfigNode&)` (typed, validated, check_keys) and a
// constructor `(const Options&, const PoseHead::Args&, LayerBuild&, const std::string& path)`.
// The role's Args carry what the parent knows (input width, number of experts, ...).
// build_layer_as<Role> reads the node's `type:`; an unknown type, or one of another role, is a
// ConfigError naming file, line and key and listing the role's valid types (docs/layers.md).
#pragma once
#include <functional>
#include <map>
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
  ParamGroups* groups = nullptr;  ///< every group of the model
  ParamGroup* group = nullptr;    ///< where param() declares; a parent may switch it (in_group)
  size_t src_vocab = 0;           ///< source vocabulary incl. specials
  size_t gloss_vocab = 0;         ///< CTC vocabulary incl. blank
  size_t frame_size = 0;          ///< values per skeleton frame (joints + counter)

  /// A copy whose parameters go to the group called `name` (created on first use).
  LayerBuild in_group(const std::string& name) const;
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
  /// A rough count of the floats this layer's own forward (not its children's) keeps on the
  /// device in a training step over `batch` sequences of `length` positions, gradients
  /// included; estimate_memory sums it over the tree. The default counts one output row of
  /// width out (G * out for a stack of G) per weight of rank >= 2, four times: the output, its
  /// gradient, and about as much again for the elementwise ops around it (bias, activation,
  /// dropout, residual, norm). Attention adds its score matrices, embeddings their own rows.
  virtual double activation_floats(double batch, double length) const;

 protected:
  /// Declares `<path>.<name>` in the build's current group.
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

/// A registry entry of one role: what the type is and how to build it from its YAML node.
template <class Role>
struct LayerFactory {
  std::string summary;
  std::function<std::unique_ptr<Role>(const ConfigNode& node, const typename Role::Args& args,
                                      LayerBuild& build, const std::string& path)>
      make;
};

/// Every registered (type, role) pair: type name -> the roles it is registered under.
std::multimap<std::string, std::string>& layer_type_roles();

/// Registers a factory under its role's registry and in the type index.
template <class Role>
struct LayerRegistrar {
  LayerRegistrar(const std::string& name, LayerFactory<Role> factory) {
    Registry<LayerFactory<Role>>::instance().add(name, std::move(factory));
    layer_type_roles().emplace(name, Role::kRole);
  }
};

/// The ConfigError for a `type:` that the role has no entry for (unknown, or another role's).
[[noreturn]] void fail_layer_type(const ConfigNode& node, const std::string& type, const std::string& role,
                                  const std::string& valid);

/// Builds the Role named by `node`'s `type:` key (`default_type` when absent). An absent node
/// builds the default type with every option at its default.
template <class Role>
std::unique_ptr<Role> build_layer_as(const ConfigNode& node, const typename Role::Args& args,
                                     LayerBuild& build, const std::string& path,
                                     const std::string& default_type = "") {
  const auto& registry = Registry<LayerFactory<Role>>::instance();
  if (node.defined() && !node.is_map())
    node.fail("", std::string("expected a ") + Role::kRole + " section (a mapping with a `type:` key)");
  const std::string type = node.get<std::string>("type", default_type);
  if (!registry.contains(type)) fail_layer_type(node, type, Role::kRole, registry.joined_names());
  return registry.get(type, Role::kRole).make(node, args, build, path);
}

/// Device memory a model would need (docs/training.md, Memory estimate), in bytes as doubles so
/// that no product of sizes can overflow.
struct MemoryEstimate {
  double parameter_bytes = 0;    ///< values, gradients and both Adam moments: 16 bytes a float
  double activation_bytes = 0;   ///< rough: one training step's activations (0 without a shape)
  size_t batch = 0, length = 0;  ///< the shape the activations are estimated for
  double total() const { return parameter_bytes + activation_bytes; }
  /// "3.42 GiB (parameters 1.10 GiB with gradients and Adam moments, activations 2.32 GiB for
  /// batch 32 x length 300)".
  std::string describe() const;
};
/// The estimate for the tree at `root`, whose parameters `groups` hold (declared, not yet
/// allocated); batch or length 0 leaves the activations out.
MemoryEstimate estimate_memory(const Layer& root, const ParamGroups& groups, size_t batch, size_t length);
/// "1.5 GiB", "12.0 MiB", "512 B".
std::string format_bytes(double bytes);

/// The distinct device buffers holding the parameters of the tree at `root` (after the groups
/// are finalized): what a decode freezes (core/gemm.hpp, FrozenWeights).
std::vector<std::shared_ptr<Storage>> parameter_storages(const Layer& root);

/// The module tree with parameter counts per module and the total.
std::string describe_tree(const Layer& root);

}  // namespace momp

/// One registration line in the layer's own file: the role, the YAML type name, the class.
#define MOMP_REGISTER_LAYER(Role, name, Class)                                                               \
  static const ::momp::LayerRegistrar<Role> MOMP_CONCAT_(momp_layer_registrar_, __LINE__)(                   \
      name,                                                                                                  \
      ::momp::LayerFactory<Role>{Class::kSummary, [](const ::momp::ConfigNode& node, const Role::Args& args, \
                                                     ::momp::LayerBuild& build, const std::string& path) {   \
                                   return std::unique_ptr<Role>(std::make_unique<Class>(                     \
                                       Class::Options::from_yaml(node), args, build, path));                 \
                                 }})
