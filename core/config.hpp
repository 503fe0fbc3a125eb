// YAML experiment configs with errors that name the file, line and key.
// A command reads only the sections it uses; each reader lists its allowed keys (check_keys),
// so a misspelt key is an error, never silently ignored.
#pragma once
#include <cmath>
#include <memory>
#include <string>
#include <type_traits>
#include <typeinfo>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "core/error.hpp"

namespace momp {

class ConfigNode {
 public:
  /// An absent node (no file): what an unset section holds.
  ConfigNode() : file_(std::make_shared<std::string>("(no file)")) {}
  /// Parses a YAML file; a syntax error names file and line. The tree is checked as it is read:
  /// every key a plain scalar, no key twice in one mapping (yaml-cpp would keep the first
  /// silently), nesting at most kMaxDepth levels; each a ConfigError naming file and line.
  static ConfigNode load_file(const std::string& path);
  static constexpr int kMaxDepth = 32;
  /// Parses YAML text (tests, --set values); `origin` stands in for the file name in errors.
  static ConfigNode load_string(const std::string& text, const std::string& origin);

  /// Applies `a.b.c=value` (value parsed as YAML) to this root. Creates missing keys: the
  /// reader's check_keys then rejects unknown ones, naming "--set".
  void apply_override(const std::string& assignment);

  bool defined() const { return node_.IsDefined() && !node_.IsNull(); }
  /// (An absent key's node is invalid in yaml-cpp: IsDefined() is the only call it allows.)
  bool is_map() const { return node_.IsDefined() && node_.IsMap(); }
  bool has(const std::string& key) const;
  /// Child node (may be undefined); its errors name the dotted path.
  ConfigNode child(const std::string& key) const;
  /// A required map section.
  ConfigNode section(const std::string& key) const;
  std::vector<std::string> keys() const;
  /// Rejects keys not in `allowed`, listing the valid ones.
  void check_keys(const std::vector<std::string>& allowed) const;

  /// Strings, booleans and lists. A number is read through one of the range-checked getters
  /// below, never here (a compile error), so every numeric option has a documented range.
  template <class T>
  T get(const std::string& key, const T& fallback) const {
    static_assert(!std::is_arithmetic_v<T> || std::is_same_v<T, bool>,
                  "read numbers with get_size, get_integer, get_number, get_probability, get_dropout, "
                  "get_weight or get_positive (a checked range)");
    return has(key) ? convert<T>(key) : fallback;
  }
  template <class T>
  T require(const std::string& key) const {
    static_assert(!std::is_arithmetic_v<T> || std::is_same_v<T, bool>,
                  "read numbers with require_size or the get_* getters (a checked range)");
    if (!has(key)) fail(key, "required key is missing");
    return convert<T>(key);
  }

  // ---- Numbers, each in a documented range (docs/design.md, Configs). An absent key gives
  // the fallback unchecked; a value outside the range is a ConfigError naming file, line and
  // key, the range and the value as written. NaN and infinities are never in range.

  /// Largest size a config may ask for (a width, a length, a count): 2^20. Products of a few
  /// sizes stay far from overflowing size_t; the memory estimate refuses what will not fit.
  static constexpr size_t kMaxSize = size_t(1) << 20;
  /// A size: an integer in [min, max] (by default >= 1 and at most kMaxSize).
  size_t get_size(const std::string& key, size_t fallback, size_t min = 1, size_t max = kMaxSize) const;
  size_t require_size(const std::string& key, size_t min = 1, size_t max = kMaxSize) const;
  /// Any other integer (seeds, indices, frequencies) in [min, max].
  long long get_integer(const std::string& key, long long fallback, long long min, long long max) const;
  /// A finite number in [min, max].
  double get_number(const std::string& key, double fallback, double min, double max) const;
  /// A probability in [0, 1].
  double get_probability(const std::string& key, double fallback) const;
  /// A dropout rate in [0, 1) (1 would drop every value), as the float the ops take.
  float get_dropout(const std::string& key, float fallback) const;
  /// A weight or scale (loss weights, noise rates, floors): finite, >= 0, within float range.
  double get_weight(const std::string& key, double fallback) const;
  /// A rate that must not be 0 (learning rates, Adam's eps): finite, > 0, within float range.
  double get_positive(const std::string& key, double fallback) const;
  /// "file:line: key 'a.b'" for messages about this node or one of its keys.
  std::string where(const std::string& key = "") const;
  [[noreturn]] void fail(const std::string& key, const std::string& what) const;

  const std::string& file() const { return *file_; }
  const std::string& path() const { return path_; }
  const YAML::Node& yaml() const { return node_; }

 private:
  ConfigNode(YAML::Node node, std::shared_ptr<std::string> file, std::string path)
      : node_(std::move(node)), file_(std::move(file)), path_(std::move(path)) {}
  std::string key_path(const std::string& key) const {
    return path_.empty() ? key : (key.empty() ? path_ : path_ + "." + key);
  }
  template <class T>
  T convert(const std::string& key) const {
    T value;
    try {
      value = node_[key].as<T>();
    } catch (const YAML::Exception&) {
      fail(key, std::string("expected ") + type_name<T>() + ", got '" + scalar_text(key) + "'");
    }
    // No option takes NaN or an infinity (a size, a rate, a weight, a probability).
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(value)) fail(key, "expected a finite number, got '" + scalar_text(key) + "'");
    }
    return value;
  }
  std::string scalar_text(const std::string& key) const;
  template <class T>
  static const char* type_name();

  YAML::Node node_;
  std::shared_ptr<std::string> file_;
  std::string path_;
};

template <>
inline const char* ConfigNode::type_name<int>() {
  return "an integer";
}
template <>
inline const char* ConfigNode::type_name<long>() {
  return "an integer";
}
template <>
inline const char* ConfigNode::type_name<unsigned long>() {
  return "a non-negative integer";
}
template <>
inline const char* ConfigNode::type_name<double>() {
  return "a number";
}
template <>
inline const char* ConfigNode::type_name<float>() {
  return "a number";
}
template <>
inline const char* ConfigNode::type_name<bool>() {
  return "true or false";
}
template <>
inline const char* ConfigNode::type_name<std::string>() {
  return "a string";
}
template <>
inline const char* ConfigNode::type_name<std::vector<int>>() {
  return "a list of integers";
}
template <>
inline const char* ConfigNode::type_name<std::vector<double>>() {
  return "a list of numbers";
}
template <>
inline const char* ConfigNode::type_name<std::vector<std::string>>() {
  return "a list of strings";
}

}  // namespace momp
