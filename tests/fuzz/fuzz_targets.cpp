#include "tests/fuzz/fuzz_targets.hpp"

#include <unistd.h>

#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <vector>

#include "core/config.hpp"
#include "experiments/data/data_config.hpp"
#include "experiments/data/pt_loader.hpp"
#include "experiments/data/synth/synth_corpus.hpp"
#include "experiments/eval/metrics.hpp"
#include "experiments/train/stage.hpp"
#include "experiments/train/training_config.hpp"
#include "layers/model.hpp"
#include "layers/sign_translator.hpp"

namespace momp::fuzz {
namespace {

namespace fs = std::filesystem;

/// Runs `read`: "" when it returns or throws a ConfigError / DataError naming `file`, else what
/// went wrong.
std::string guarded(const std::string& file, const std::function<void()>& read) {
  std::string message;
  try {
    read();
    return "";
  } catch (const ConfigError& e) {
    message = e.what();
  } catch (const DataError& e) {
    message = e.what();
  } catch (const std::exception& e) {
    return std::string("an exception other than ConfigError or DataError: ") + e.what();
  } catch (...) {
    return "an exception of no std::exception type";
  }
  return message.find(file) == std::string::npos ? "a message naming no file ('" + file + "'): " + message
                                                 : "";
}

/// A directory of this process for the files a target writes (each run overwrites them).
const std::string& scratch_dir() {
  static const std::string dir = [] {
    const fs::path p = fs::temp_directory_path() / ("momp-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p.string();
  }();
  return dir;
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

/// The bytes after the first one, split at NUL bytes into at most `parts` pieces (the last
/// keeps any further NULs).
std::vector<std::string> split_parts(const uint8_t* data, size_t size, size_t parts) {
  std::vector<std::string> out(1);
  for (size_t i = 1; i < size; ++i) {
    if (data[i] == 0 && out.size() < parts)
      out.emplace_back();
    else
      out.back() += (char)data[i];
  }
  return out;
}

}  // namespace

std::string config(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return guarded("fuzz.yaml", [&] {
    ConfigNode root = ConfigNode::load_string(text, "fuzz.yaml");
    if (root.has("model")) {
      const ConfigNode model = root.section("model");
      if (is_translator(model))
        build_translator(model, {11, 7, 150, 4, 20});
      else
        build_model(model, {11, 7, 151, 4, 20});
    }
    if (root.has("data")) DataConfig::from_config(root);
    if (root.has("training")) {
      const TrainingConfig t = TrainingConfig::from_config(root);
      StageContext context;
      context.max_steps = t.max_steps;
      context.groups = {"main", "gating"};
      build_stage(t.stage, context);
    }
    if (root.has("synth")) synth::SynthConfig::from_node(root.section("synth"));
  });
}

std::string pt_files(const uint8_t* data, size_t size) {
  if (size == 0) return "";
  const std::string prefix = scratch_dir() + "/split";
  const std::vector<std::string> parts = split_parts(data, size, 5);
  const char* const exts[] = {".text", ".gloss", ".files", ".skels", ".prims"};
  for (size_t i = 0; i < 5; ++i) {
    if (i < parts.size())
      write_file(prefix + exts[i], parts[i]);
    else
      fs::remove(prefix + exts[i]);
  }
  LoadOptions o;
  o.skip_frames = 1 + (data[0] & 3);
  o.src = (data[0] & 4) ? "gloss" : "text";
  o.gloss_cleanup = (data[0] & 8) ? GlossCleanup::phoenix : GlossCleanup::none;
  o.length_filter = (data[0] & 16) != 0;
  o.max_sent_length = 1 + (data[0] >> 5);
  return guarded(prefix, [&] { load_pt_split("train", prefix, o); });
}

std::string score(const uint8_t* data, size_t size) {
  if (size == 0) return "";
  const std::string hyp = scratch_dir() + "/hyp.txt", ref = scratch_dir() + "/ref.txt";
  const std::vector<std::string> parts = split_parts(data, size, 2);
  write_file(hyp, parts[0]);
  write_file(ref, parts.size() > 1 ? parts[1] : "");
  std::string bad;
  const std::string problem = guarded(scratch_dir(), [&] {
    for (const auto& [name, value] : metrics::score_files(hyp, ref, (data[0] & 1) != 0))
      if (!std::isfinite(value)) bad = name + " is " + std::to_string(value);
  });
  return problem.empty() && !bad.empty() ? "a score that is not finite: " + bad : problem;
}

}  // namespace momp::fuzz
