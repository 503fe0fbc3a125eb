#include "core/params.hpp"

#include <cmath>

#include "core/kernel_source.hpp"
#include "core/host_rng.hpp"

namespace momp {

Param* ParamGroup::add(const std::string& name, const Shape& shape, Init init) {
  MOMP_CHECK(!finalized(), "parameter group '" << name_ << "': add(" << name << ") after finalize");
  MOMP_CHECK(names_.insert(name).second,
             "parameter group '" << name_ << "': '" << name << "' declared twice");
  auto p = std::make_unique<Param>();
  p->name = name;
  p->shape = shape;
  p->init = init;
  p->offset = size_;
  size_ += round_up(shape_numel(shape), 16);  // 64-byte aligned views for vector loads
  params_.push_back(std::move(p));
  return params_.back().get();
}

std::vector<float> initial_values(const Param& p, uint64_t seed) {
  size_t n = shape_numel(p.shape);
  std::vector<float> v(n, 0.0f);
  // Each parameter's stream depends on the seed and its name only, so adding a parameter
  // elsewhere does not change the others' initial values.
  HostRng rng(seed ^ fnv1a(p.name));
  switch (p.init) {
    case Init::zeros:
      break;
    case Init::ones:
      std::fill(v.begin(), v.end(), 1.0f);
      break;
    case Init::xavier_uniform: {
      // PyTorch's convention for a [out, in] weight: fan_in = in, fan_out = out.
      size_t fan_out = p.shape.size() >= 2 ? p.shape[0] : n;
      size_t fan_in = p.shape.size() >= 2 ? n / p.shape[0] : n;
      double a = std::sqrt(6.0 / double(fan_in + fan_out));
      for (auto& x : v) x = (float)rng.uniform(-a, a);
      break;
    }
    case Init::xavier_uniform_stacked: {
      size_t fan_out = p.shape.size() >= 3 ? p.shape[p.shape.size() - 2] : n;
      size_t fan_in = p.shape.size() >= 3 ? p.shape.back() : n;
      double a = std::sqrt(6.0 / double(fan_in + fan_out));
      for (auto& x : v) x = (float)rng.uniform(-a, a);
      break;
    }
    case Init::normal_001: {
      for (auto& x : v) {  // Box-Muller on the portable host RNG
        double u1 = std::max(rng.uniform(), 1e-300), u2 = rng.uniform();
        x = (float)(0.01 * std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
      }
      break;
    }
  }
  if (p.zero_row >= 0 && p.shape.size() >= 2) {
    size_t row = n / p.shape[0];
    MOMP_CHECK((size_t)p.zero_row < p.shape[0],
               p.name << ": zero_row " << p.zero_row << " outside " << shape_str(p.shape));
    std::fill(v.begin() + p.zero_row * row, v.begin() + (p.zero_row + 1) * row, 0.0f);
  }
  return v;
}

void ParamGroup::finalize(Device& device, uint64_t seed) {
  MOMP_CHECK(!finalized(), "parameter group '" << name_ << "' finalized twice");
  size_t n = std::max<size_t>(size_, 16);
  values_ = Tensor::zeros(device, {n});
  grads_ = Tensor::zeros(device, {n});
  m_ = Tensor::zeros(device, {n});
  v_ = Tensor::zeros(device, {n});
  std::vector<float> host(n, 0.0f);
  for (auto& p : params_) {
    auto init = initial_values(*p, seed);
    std::copy(init.begin(), init.end(), host.begin() + p->offset);
    auto state = std::make_shared<VarState>();
    state->value = Tensor(values_.storage(), values_.offset() + p->offset, p->shape, DType::f32);
    state->grad = Tensor(grads_.storage(), grads_.offset() + p->offset, p->shape, DType::f32);
    state->requires_grad = requires_grad_;
    state->is_parameter = true;
    p->var = Var(state);
  }
  values_.copy_from_host(host);
}

void ParamGroup::set_trainable(bool on) {
  trainable_ = on;
  if (!on) set_requires_grad(false);
}

void ParamGroup::set_requires_grad(bool on) {
  on = on && trainable_;
  requires_grad_ = on;
  for (auto& p : params_)
    if (p->var.defined()) p->var.state()->requires_grad = on;
}

void ParamGroup::zero_grad() {
  MOMP_CHECK(finalized(), "zero_grad on the unfinalized group '" << name_ << "'");
  grads_.fill_zero();
}

size_t ParamGroup::count() const {
  size_t c = 0;
  for (const auto& p : params_) c += shape_numel(p->shape);
  return c;
}

ParamGroup& ParamGroups::get(const std::string& name) {
  if (ParamGroup* g = find(name)) return *g;
  MOMP_CHECK(!name.empty(), "parameter groups: a group needs a name");
  groups_.push_back(std::make_unique<ParamGroup>(name));
  return *groups_.back();
}

ParamGroup* ParamGroups::find(const std::string& name) const {
  for (const auto& g : groups_)
    if (g->name() == name) return g.get();
  return nullptr;
}

std::vector<ParamGroup*> ParamGroups::pointers() const {
  std::vector<ParamGroup*> out;
  for (const auto& g : groups_) out.push_back(g.get());
  return out;
}

size_t ParamGroups::count() const {
  size_t n = 0;
  for (const auto& g : groups_) n += g->count();
  return n;
}

void ParamGroups::finalize(Device& device, uint64_t seed) {
  for (size_t i = 0; i < groups_.size(); ++i) groups_[i]->finalize(device, seed + i);
}

}  // namespace momp
