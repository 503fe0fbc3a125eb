// `data:` section reader.
#include "experiments/data/data_config.hpp"

#include <filesystem>
#include <utility>

namespace momp {

DataConfig DataConfig::from_node(const ConfigNode& node) {
  node.check_keys({"src", "trg", "files", "gloss", "gloss_cleanup", "train", "dev", "test", "skip_frames",
                   "max_sent_length", "src_vocab", "gloss_vocab"});
  DataConfig c;
  c.src = node.get<std::string>("src", c.src);
  if (c.src != "text" && c.src != "gloss") node.fail("src", "expected text or gloss, got '" + c.src + "'");
  c.trg = node.get<std::string>("trg", c.trg);
  c.files = node.get<std::string>("files", c.files);
  c.gloss = node.get<std::string>("gloss", c.gloss);
  using Ext = std::pair<const char*, const std::string*>;
  for (const Ext& ext : {Ext{"trg", &c.trg}, Ext{"files", &c.files}, Ext{"gloss", &c.gloss}}) {
    const std::string& v = *ext.second;
    if (v.empty() || v.find_first_of("./ ") != std::string::npos)
      node.fail(ext.first, "expected a file extension without '.', '/' or spaces, got '" + v + "'");
  }
  const std::string cleanup = node.get<std::string>("gloss_cleanup", "none");
  if (cleanup == "phoenix")
    c.gloss_cleanup = GlossCleanup::phoenix;
  else if (cleanup != "none")
    node.fail("gloss_cleanup", "expected none or phoenix, got '" + cleanup + "'");
  c.train = node.require<std::string>("train");
  c.dev = node.require<std::string>("dev");
  c.test = node.require<std::string>("test");
  namespace fs = std::filesystem;
  const char* const splits[] = {"train", "dev", "test"};
  for (const char* key : splits)
    if (c.prefix(key).empty()) node.fail(key, "expected a path prefix, got an empty string");
  // Two splits on one prefix would read (and momp synth write) the same files.
  for (size_t i = 0; i < 3; ++i)
    for (size_t j = 0; j < i; ++j)
      if (fs::path(c.prefix(splits[i])).lexically_normal() ==
          fs::path(c.prefix(splits[j])).lexically_normal())
        node.fail(splits[i], "'" + c.prefix(splits[i]) + "' is also the " + splits[j] +
                                 " prefix; each split needs its own files");
  c.skip_frames = (int)node.get_size("skip_frames", c.skip_frames, 1, 1000);
  c.max_sent_length = (int)node.get_size("max_sent_length", c.max_sent_length);
  c.src_vocab = node.get<std::string>("src_vocab", "");
  c.gloss_vocab = node.get<std::string>("gloss_vocab", "");
  // A directory where a file belongs: named with its key here, not as a read error later.
  std::error_code ec;
  for (const Ext& vocab : {Ext{"src_vocab", &c.src_vocab}, Ext{"gloss_vocab", &c.gloss_vocab}})
    if (!vocab.second->empty() && fs::is_directory(*vocab.second, ec))
      node.fail(vocab.first, "'" + *vocab.second + "' is a directory, expected a vocabulary file");
  for (const char* key : splits)
    for (const std::string& ext : {std::string("text"), c.gloss, c.trg, c.files, std::string("prims")}) {
      const std::string path = c.prefix(key) + "." + ext;
      if (fs::is_directory(path, ec))
        node.fail(key, "'" + path + "' is a directory, expected a file of the split");
    }
  return c;
}

void DataConfig::make_absolute(const std::string& base) {
  namespace fs = std::filesystem;
  fs::path b = base.empty() ? fs::current_path() : fs::path(base);
  for (std::string* p : {&train, &dev, &test, &src_vocab, &gloss_vocab})
    if (!p->empty() && fs::path(*p).is_relative()) *p = (b / *p).lexically_normal().string();
}

const std::string& DataConfig::prefix(const std::string& split) const {
  if (split == "train") return train;
  if (split == "dev") return dev;
  if (split == "test") return test;
  throw ConfigError("data: unknown split '" + split + "'; valid choices: train, dev, test");
}

LoadOptions DataConfig::load_options(const std::string& split) const {
  LoadOptions o;
  o.src = src;
  o.trg = trg;
  o.files = files;
  o.gloss = gloss;
  o.gloss_cleanup = gloss_cleanup;
  o.skip_frames = skip_frames;
  o.max_sent_length = max_sent_length;
  o.length_filter = split == "train";
  return o;
}

}  // namespace momp
