// The `data:` section of an experiment config (docs/design.md, Configs; keys follow PT's
// Base.yaml).
// Every key is validated: an unknown key or a wrong type is a ConfigError naming file:line:key.
#pragma once
#include <string>

#include "core/config.hpp"
#include "experiments/data/pt_loader.hpp"

namespace momp {

struct DataConfig {
  std::string src = "text";     ///< source: text (T2P) or gloss (G2P)
  std::string trg = "skels";    ///< target extension: skels
  std::string files = "files";  ///< sequence-id extension
  std::string gloss = "gloss";  ///< gloss (CTC target) extension; also the source for src: gloss
  /// gloss_cleanup: none (the lines as written: PT-format files) or phoenix (clean_phoenix_gloss,
  /// for the raw PHOENIX annotation)
  GlossCleanup gloss_cleanup = GlossCleanup::none;
  std::string train, dev, test;  ///< split path prefixes without extension (required)
  int skip_frames = 1;           ///< keep every k-th frame
  int max_sent_length = 300;     ///< train filter on source tokens and frames
  std::string src_vocab;         ///< optional source vocabulary file ("" = build from train)
  std::string gloss_vocab;       ///< optional gloss vocabulary file ("" = build from train)

  /// Reads and validates a `data:` section node.
  static DataConfig from_node(const ConfigNode& data);
  /// Reads the `data:` section of a config root (a ConfigError when it is missing).
  static DataConfig from_config(const ConfigNode& root) { return from_node(root.section("data")); }

  /// Makes relative split prefixes and vocabulary paths absolute against `base` (default: the
  /// working directory), e.g. for the copy of the config stored in a run directory.
  void make_absolute(const std::string& base = "");

  /// Loader options for one split: the length filter is on for train only (as in PT).
  LoadOptions load_options(const std::string& split) const;
  /// The prefix of split "train", "dev" or "test".
  const std::string& prefix(const std::string& split) const;
  /// Loads one split.
  Split load(const std::string& split, LoadReport* report = nullptr) const {
    return load_pt_split(split, prefix(split), load_options(split), report);
  }
};

}  // namespace momp
