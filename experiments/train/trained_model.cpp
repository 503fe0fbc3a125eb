#include "experiments/train/trained_model.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/checkpoint.hpp"
#include "experiments/data/corpus.hpp"

namespace momp {

namespace fs = std::filesystem;

namespace {

std::string read_run_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": missing; it is written by `momp train` into its run directory");
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TrainedModel load_trained_model(Device& device, const ConfigNode& root, const std::string& checkpoint) {
  TrainedModel m;
  const ConfigNode training = root.section("training");
  m.run_dir = training.require<std::string>("model_dir");
  auto file = [&](const char* name) { return (fs::path(m.run_dir) / name).string(); };
  m.checkpoint = checkpoint.empty() ? file("best.ckpt") : checkpoint;
  if (!fs::exists(m.checkpoint))
    throw Error(
        m.checkpoint + ": no such checkpoint" +
        (checkpoint.empty() ? std::string("; train first (momp train), or name one with --ckpt") : ""));
  m.vocabs = load_run_dir_vocabularies(m.run_dir);
  std::istringstream frame(read_run_file(file("start_frame.txt")));
  for (float v; frame >> v;) m.start_frame.push_back(v);
  if (m.start_frame.size() != (size_t)kFrameValues)
    throw DataError(file("start_frame.txt") + ": expected " + std::to_string(kFrameValues) +
                    " values, found " + std::to_string(m.start_frame.size()));
  const nlohmann::json stats = nlohmann::json::parse(read_run_file(file("data_stats.json")));
  m.max_train_frames = stats.at("max_train_frames").get<size_t>();
  // The memory check: decoding batches of training.batch_size up to the longest train sequence.
  const size_t batch = training.get_size("batch_size", 32, 1, 65536);
  m.built = build_model(
      root.section("model"),
      {m.vocabs.source.size(), m.vocabs.gloss.size(), kFrameValues, batch, m.max_train_frames}, &device);
  m.state = load_checkpoint(m.checkpoint, m.built.groups->pointers(), false);
  return m;
}

}  // namespace momp
