// Checkpoints as safetensors files (the Hugging Face safetensors format): parameter values as
// `model.<name>`, Adam moments as `optim.<group>.m.<name>` / `optim.<group>.v.<name>`, and one
// JSON metadata entry ("momp") with the training state. Saving goes through AtomicFile
// (core/atomic_output.hpp: temporary file, fsync, rename), so a crash never leaves a
// half-written checkpoint; loading checks every name and shape.
#pragma once
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/params.hpp"

namespace momp {

/// A host tensor to write: name, shape, float32 values.
struct NamedTensor {
  std::string name;
  Shape shape;
  std::vector<float> values;
};

/// Writes a safetensors file atomically (AtomicFile: temp file in the same folder, fsync,
/// rename; OutputError naming the file on failure).
/// `metadata` goes into `__metadata__` as string values.
void write_safetensors(const std::string& path, const std::vector<NamedTensor>& tensors,
                       const std::map<std::string, std::string>& metadata);

/// A parsed safetensors file (float32 tensors only, which is all momp writes).
class SafetensorsFile {
 public:
  /// Reads and validates the header; errors name the file and what is wrong.
  explicit SafetensorsFile(const std::string& path);
  const std::string& path() const { return path_; }
  bool has(const std::string& name) const { return entries_.count(name) != 0; }
  const Shape& shape(const std::string& name) const;
  std::vector<float> read(const std::string& name) const;
  std::vector<std::string> names() const;
  const std::map<std::string, std::string>& metadata() const { return metadata_; }

 private:
  struct Entry {
    Shape shape;
    size_t begin = 0, end = 0;
  };
  std::string path_;
  size_t data_start_ = 0;
  std::map<std::string, Entry> entries_;
  std::map<std::string, std::string> metadata_;
};

/// Saves every group's parameters and Adam moments plus `state` (as JSON under "momp") and
/// `extra` tensors of the caller's (the trainer's noise statistics), which must not use the
/// `model.` or `optim.` prefixes. One device read per buffer of each group.
void save_checkpoint(const std::string& path, const std::vector<const ParamGroup*>& groups,
                     const nlohmann::json& state, const std::vector<NamedTensor>& extra = {});

/// Loads values (and moments when `with_optimizer`) into the groups. Every parameter must be
/// present with its shape, and the file may hold no model tensor the groups lack: a mismatch
/// throws naming the tensor, both shapes and the file. Returns the "momp" state.
nlohmann::json load_checkpoint(const std::string& path, const std::vector<ParamGroup*>& groups,
                               bool with_optimizer = true);

/// Points `link` (e.g. run/best.ckpt) at `target` atomically (symlink to a temp name, rename).
void update_checkpoint_link(const std::string& link, const std::string& target);

}  // namespace momp
