#include "core/layer.hpp"

#include <algorithm>
#include <cstdio>
#include <sstream>

namespace momp {

size_t Layer::param_count() const {
  size_t n = 0;
  for (const Param* p : params_) n += shape_numel(p->shape);
  for (const Layer* c : child_ptrs_) n += c->param_count();
  return n;
}

void Layer::visit(const std::function<void(const Layer&, int)>& fn, int depth) const {
  fn(*this, depth);
  for (const Layer* c : child_ptrs_) c->visit(fn, depth + 1);
}

std::vector<std::shared_ptr<Storage>> parameter_storages(const Layer& root) {
  std::vector<std::shared_ptr<Storage>> out;
  root.visit([&](const Layer& layer, int) {
    for (const Param* p : layer.own_params()) {
      const std::shared_ptr<Storage>& s = p->var.value().storage();
      if (s && std::find(out.begin(), out.end(), s) == out.end()) out.push_back(s);
    }
  });
  return out;
}

double Layer::activation_floats(double batch, double length) const {
  double per_row = 0;
  for (const Param* p : params_)
    if (p->shape.size() >= 2) per_row += (double)shape_numel(p->shape) / (double)p->shape.back();
  return 4.0 * batch * length * per_row;
}

std::string format_bytes(double bytes) {
  char buf[64];
  if (bytes >= 1024.0 * 1024 * 1024)
    std::snprintf(buf, sizeof buf, "%.2f GiB", bytes / (1024.0 * 1024 * 1024));
  else if (bytes >= 1024.0 * 1024)
    std::snprintf(buf, sizeof buf, "%.1f MiB", bytes / (1024.0 * 1024));
  else
    std::snprintf(buf, sizeof buf, "%.0f B", bytes);
  return buf;
}

std::string MemoryEstimate::describe() const {
  std::string s = format_bytes(total()) + " (parameters " + format_bytes(parameter_bytes) +
                  " with gradients and Adam moments";
  if (batch > 0 && length > 0)
    s += ", activations " + format_bytes(activation_bytes) + " for batch " + std::to_string(batch) +
         " x length " + std::to_string(length);
  return s + ")";
}

MemoryEstimate estimate_memory(const Layer& root, const ParamGroups& groups, size_t batch, size_t length) {
  MemoryEstimate m;
  m.batch = batch;
  m.length = length;
  for (const auto& g : groups.all()) m.parameter_bytes += 16.0 * (double)g->size();
  if (batch > 0 && length > 0) {
    double floats = 0;
    root.visit([&](const Layer& l, int) { floats += l.activation_floats((double)batch, (double)length); });
    m.activation_bytes = 4.0 * floats;
  }
  return m;
}

LayerBuild LayerBuild::in_group(const std::string& name) const {
  MOMP_CHECK(groups, "LayerBuild: no parameter groups to take group '" << name << "' from");
  LayerBuild b = *this;
  b.group = &groups->get(name);
  return b;
}

Param* Layer::param(LayerBuild& build, const std::string& name, const Shape& shape, Init init) {
  MOMP_CHECK(build.group, "layer " << path_ << ": no parameter group to declare '" << name << "' in");
  Param* p = build.group->add(sub(name), shape, init);
  params_.push_back(p);
  return p;
}

std::multimap<std::string, std::string>& layer_type_roles() {
  static std::multimap<std::string, std::string> index;
  return index;
}

void fail_layer_type(const ConfigNode& node, const std::string& type, const std::string& role,
                     const std::string& valid) {
  const std::string choices = "; valid " + role + " types: " + valid;
  if (type.empty()) node.fail("type", "required key is missing" + choices);
  std::string others;
  auto range = layer_type_roles().equal_range(type);
  for (auto it = range.first; it != range.second; ++it)
    others += (others.empty() ? "" : " and ") + it->second;
  if (!others.empty())
    node.fail("type",
              "'" + type + "' is a " + others + " type and cannot be the " + role + " here" + choices);
  node.fail("type", "unknown " + role + " type '" + type + "'" + choices);
}

std::string describe_tree(const Layer& root) {
  std::ostringstream os;
  root.visit([&](const Layer& l, int depth) {
    std::string name = l.path().empty() ? "(model)" : l.path().substr(l.path().rfind('.') + 1);
    std::string left = std::string(2 * depth, ' ') + name + " (" + l.type() + ")";
    std::string d = l.describe();
    char line[512];
    std::snprintf(line, sizeof line, "%-48s %12zu  %s\n", left.c_str(), l.param_count(), d.c_str());
    os << line;
  });
  char total[128];
  std::snprintf(total, sizeof total, "%-48s %12zu\n", "total parameters", root.param_count());
  os << total;
  return os.str();
}

}  // namespace momp
