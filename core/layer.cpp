#include "core/layer.hpp"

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

Param* Layer::param(LayerBuild& build, const std::string& name, const Shape& shape, Init init) {
  MOMP_CHECK(build.group, "layer " << path_ << ": no parameter group to declare '" << name << "' in");
  Param* p = build.group->add(sub(name), shape, init);
  params_.push_back(p);
  return p;
}

std::unique_ptr<Layer> build_layer(const ConfigNode& node, LayerBuild& build,
                                   const std::string& path, const std::string& default_type) {
  if (!node.is_map()) node.fail("", "expected a layer section (a mapping with a `type:` key)");
  std::string type = node.get<std::string>("type", default_type);
  if (type.empty()) node.fail("type", "required key is missing; valid types: " + Registry<LayerType>::instance().joined_names());
  const auto& registry = Registry<LayerType>::instance();
  if (!registry.contains(type))
    node.fail("type", "unknown layer type '" + type + "'; valid types: " + registry.joined_names());
  return registry.get(type, "layer").make(node, build, path);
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
