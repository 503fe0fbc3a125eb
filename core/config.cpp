#include "core/config.hpp"

#include <cfloat>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace momp {

ConfigNode ConfigNode::load_file(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw ConfigError(path + ": is a directory, expected a YAML config file");
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot open the config file");
  std::stringstream ss;
  ss << in.rdbuf();
  return load_string(ss.str(), path);
}

namespace {

std::string line_of(const std::string& origin, const YAML::Mark& mark) {
  return mark.is_null() || mark.line < 0 ? origin : origin + ":" + std::to_string(mark.line + 1);
}

/// The checks load_string promises: scalar keys, no duplicate key in a mapping, bounded depth.
void check_tree(const YAML::Node& node, const std::string& origin, const std::string& path, int depth) {
  if (depth > ConfigNode::kMaxDepth)
    throw ConfigError(line_of(origin, node.Mark()) + ": nesting deeper than " +
                      std::to_string(ConfigNode::kMaxDepth) + " levels" +
                      (path.empty() ? "" : " under '" + path + "'"));
  if (node.IsSequence()) {
    for (const auto& item : node) check_tree(item, origin, path, depth + 1);
  } else if (node.IsMap()) {
    std::map<std::string, int> seen;  // key -> its line
    for (const auto& kv : node) {
      if (!kv.first.IsScalar())
        throw ConfigError(line_of(origin, kv.first.Mark()) +
                          ": a key must be a plain name, not a list or mapping" +
                          (path.empty() ? "" : " (under '" + path + "')"));
      const std::string key = kv.first.Scalar(), key_path = path.empty() ? key : path + "." + key;
      auto [it, fresh] = seen.emplace(key, kv.first.Mark().line + 1);
      if (!fresh)
        throw ConfigError(line_of(origin, kv.first.Mark()) + ": key '" + key_path +
                          "' is given twice (first at line " + std::to_string(it->second) + ")");
      check_tree(kv.second, origin, key_path, depth + 1);
    }
  }
}

}  // namespace

ConfigNode ConfigNode::load_string(const std::string& text, const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(origin + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    throw ConfigError(origin + ": cannot read the YAML: " + e.msg);
  }
  if (!root.IsDefined() || root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  if (!root.IsMap()) throw ConfigError(origin + ": expected a YAML mapping at the top level");
  check_tree(root, origin, "", 0);
  return ConfigNode(root, std::make_shared<std::string>(origin), "");
}

void ConfigNode::apply_override(const std::string& assignment) {
  auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("--set " + assignment + ": expected key.path=value");
  std::string key = assignment.substr(0, eq);
  std::string value_text = assignment.substr(eq + 1);
  YAML::Node value;
  try {
    value = YAML::Load(value_text);
  } catch (const YAML::Exception& e) {
    throw ConfigError("--set " + assignment + ": the value is not valid YAML: " + e.msg);
  }
  check_tree(value, "--set " + assignment, "", 1);
  std::vector<std::string> parts;
  std::stringstream ks(key);
  for (std::string p; std::getline(ks, p, '.');) {
    if (p.empty()) throw ConfigError("--set " + assignment + ": empty key component");
    parts.push_back(p);
  }
  // yaml-cpp nodes are handles: walk with copies and assign through them.
  YAML::Node cur = node_;
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    if (cur[parts[i]].IsDefined() && !cur[parts[i]].IsMap())
      throw ConfigError("--set " + assignment + ": '" + parts[i] + "' is not a section");
    if (!cur[parts[i]].IsDefined()) cur[parts[i]] = YAML::Node(YAML::NodeType::Map);
    YAML::Node next = cur[parts[i]];
    cur.reset(next);
  }
  cur[parts.back()] = value;
}

bool ConfigNode::has(const std::string& key) const {
  if (!is_map()) return false;
  YAML::Node c = node_[key];
  return c.IsDefined() && !c.IsNull();
}

ConfigNode ConfigNode::child(const std::string& key) const {
  // An absent key gives a fresh null node, not yaml-cpp's invalid one: that one throws on
  // anything but IsDefined(), copy-assignment included.
  if (is_map()) {
    YAML::Node c = node_[key];
    if (c.IsDefined()) return ConfigNode(c, file_, key_path(key));
  }
  return ConfigNode(YAML::Node(), file_, key_path(key));
}

ConfigNode ConfigNode::section(const std::string& key) const {
  if (!has(key)) fail(key, "required section is missing");
  ConfigNode c = child(key);
  if (!c.is_map()) fail(key, "expected a mapping (a section of keys)");
  return c;
}

std::vector<std::string> ConfigNode::keys() const {
  std::vector<std::string> out;
  if (!is_map()) return out;
  for (const auto& kv : node_) out.push_back(kv.first.as<std::string>());
  return out;
}

void ConfigNode::check_keys(const std::vector<std::string>& allowed) const {
  for (const auto& k : keys()) {
    bool ok = false;
    for (const auto& a : allowed) ok = ok || a == k;
    if (!ok) {
      std::string valid;
      for (const auto& a : allowed) valid += (valid.empty() ? "" : ", ") + a;
      fail(k, "unknown key; valid keys here: " + valid);
    }
  }
}

std::string ConfigNode::where(const std::string& key) const {
  if (!defined()) {  // an absent (or null) section: no line of its own to name
    std::string kp = key_path(key);
    return *file_ + (kp.empty() ? "" : ": key '" + kp + "'");
  }
  YAML::Mark mark = node_.Mark();
  if (!key.empty() && node_.IsMap()) {
    // The key's own line: find it among the map's keys.
    for (const auto& kv : node_)
      if (kv.first.as<std::string>() == key) mark = kv.first.Mark();
  }
  std::string loc = *file_;
  if (mark.line >= 0 && !mark.is_null()) {
    loc += ":" + std::to_string(mark.line + 1);
  } else {
    loc += " (--set)";
  }
  std::string kp = key_path(key);
  return loc + (kp.empty() ? "" : ": key '" + kp + "'");
}

void ConfigNode::fail(const std::string& key, const std::string& what) const {
  throw ConfigError(where(key) + ": " + what);
}

namespace {

std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

}  // namespace

long long ConfigNode::get_integer(const std::string& key, long long fallback, long long min,
                                  long long max) const {
  if (!has(key)) return fallback;
  const std::string range = "[" + std::to_string(min) + ", " + std::to_string(max) + "]";
  long long v = 0;
  try {
    v = node_[key].as<long long>();
  } catch (const YAML::Exception&) {
    fail(key, "expected an integer in " + range + ", got '" + scalar_text(key) + "'");
  }
  if (v < min || v > max) fail(key, "expected an integer in " + range + ", got '" + scalar_text(key) + "'");
  return v;
}

size_t ConfigNode::get_size(const std::string& key, size_t fallback, size_t min, size_t max) const {
  return has(key) ? (size_t)get_integer(key, 0, (long long)min, (long long)max) : fallback;
}

size_t ConfigNode::require_size(const std::string& key, size_t min, size_t max) const {
  if (!has(key)) fail(key, "required key is missing");
  return get_size(key, 0, min, max);
}

double ConfigNode::get_number(const std::string& key, double fallback, double min, double max) const {
  if (!has(key)) return fallback;
  const std::string expected =
      "expected a finite number in [" + number_text(min) + ", " + number_text(max) + "]";
  double v = 0;
  try {
    v = node_[key].as<double>();
  } catch (const YAML::Exception&) {
    fail(key, expected + ", got '" + scalar_text(key) + "'");
  }
  if (!std::isfinite(v) || v < min || v > max) fail(key, expected + ", got '" + scalar_text(key) + "'");
  return v;
}

double ConfigNode::get_probability(const std::string& key, double fallback) const {
  return get_number(key, fallback, 0.0, 1.0);
}

float ConfigNode::get_dropout(const std::string& key, float fallback) const {
  if (!has(key)) return fallback;
  const float p = (float)get_number(key, 0.0, 0.0, 1.0);
  if (p >= 1.0f)
    fail(key, "expected a dropout rate in [0, 1) (1 drops every value), got '" + scalar_text(key) + "'");
  return p;
}

double ConfigNode::get_weight(const std::string& key, double fallback) const {
  return get_number(key, fallback, 0.0, FLT_MAX);
}

double ConfigNode::get_positive(const std::string& key, double fallback) const {
  if (!has(key)) return fallback;
  const double v = get_number(key, 0.0, 0.0, FLT_MAX);
  if (!(v > 0.0)) fail(key, "expected a finite number > 0, got '" + scalar_text(key) + "'");
  return v;
}

std::string ConfigNode::scalar_text(const std::string& key) const {
  YAML::Node c = node_[key];
  if (c.IsScalar()) return c.Scalar();
  std::stringstream ss;
  ss << c;
  std::string s = ss.str();
  for (auto& ch : s)
    if (ch == '\n') ch = ' ';
  return s;
}

}  // namespace momp
