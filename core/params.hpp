// Parameter groups: each group's values, gradients and Adam moments live in four flat device
// buffers; a parameter is a view into them (docs/design.md). One launch updates a group, one fill
// zeroes its gradients, and freezing it is one flag that the ops read at forward time.
#pragma once
#include <functional>
#include <map>
#include <set>
#include <memory>
#include <string>
#include <vector>

#include "core/autograd.hpp"

namespace momp {

/// xavier_uniform_stacked: a stack [G, out, in] of G weights, each Xavier-uniform over its own
/// fan_in = in, fan_out = out (the mixture's per-expert weights, docs/moe.md).
enum class Init { zeros, ones, xavier_uniform, normal_001, xavier_uniform_stacked };

struct Param {
  std::string name;  ///< full module path, e.g. "encoder.layers.0.attn.q.weight"
  Shape shape;
  Init init = Init::xavier_uniform;
  int zero_row = -1;  ///< a row set to 0 after init (an embedding's padding row), or -1
  size_t offset = 0;  ///< in floats, into the group's flat buffers (aligned to 16)
  Var var;            ///< valid after ParamGroup::finalize()
};

class ParamGroup {
 public:
  explicit ParamGroup(std::string name) : name_(std::move(name)) {}
  const std::string& name() const { return name_; }

  /// Declares a parameter (before finalize). The returned pointer stays valid.
  Param* add(const std::string& name, const Shape& shape, Init init);
  /// Allocates the flat buffers and initialises every parameter from `seed` (host RNG, one upload).
  void finalize(Device& device, uint64_t seed);
  bool finalized() const { return values_.defined(); }

  /// Whether this step's ops record gradients for the group (training stages flip it); always
  /// off for a group that is not trainable.
  void set_requires_grad(bool on);
  /// A group of buffers (batch-norm running statistics): saved in checkpoints like parameters,
  /// never given a gradient or an optimizer step.
  void set_trainable(bool on);
  bool trainable() const { return trainable_; }
  bool requires_grad() const { return requires_grad_; }
  /// One fill launch over the group's gradient buffer.
  void zero_grad();

  size_t size() const { return size_; }  ///< floats including alignment padding
  size_t count() const;                  ///< parameters proper (no padding)
  const std::vector<std::unique_ptr<Param>>& params() const { return params_; }
  const Tensor& values() const { return values_; }
  const Tensor& grads() const { return grads_; }
  const Tensor& adam_m() const { return m_; }
  const Tensor& adam_v() const { return v_; }

 private:
  std::string name_;
  std::vector<std::unique_ptr<Param>> params_;
  std::set<std::string> names_;  ///< for the declared-twice check (a linear scan is quadratic)
  size_t size_ = 0;
  bool requires_grad_ = true;
  bool trainable_ = true;
  Tensor values_, grads_, m_, v_;
};

/// The named groups of one model, in the order the layers first asked for them. Layers declare
/// their parameters into a group by name (LayerBuild::in_group); the trainer gives each group
/// its learning rate and the stages freeze groups by name.
class ParamGroups {
 public:
  /// The group called `name`, created empty on first use. Pointers stay valid.
  ParamGroup& get(const std::string& name);
  /// The group called `name` or nullptr.
  ParamGroup* find(const std::string& name) const;
  const std::vector<std::unique_ptr<ParamGroup>>& all() const { return groups_; }
  std::vector<ParamGroup*> pointers() const;
  /// Parameters over every group.
  size_t count() const;
  /// Finalizes group i with seed + i (the order the groups were created in).
  void finalize(Device& device, uint64_t seed);

 private:
  std::vector<std::unique_ptr<ParamGroup>> groups_;
};

/// Host-side initial values of one parameter (Xavier-uniform with gain 1 for >= 2 dims, as PT).
std::vector<float> initial_values(const Param& p, uint64_t seed);

}  // namespace momp
