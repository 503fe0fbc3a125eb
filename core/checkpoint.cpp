#include "core/checkpoint.hpp"

#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "core/atomic_output.hpp"

namespace momp {

namespace fs = std::filesystem;

namespace {

// Fault injection for the tests (docs/training.md): MOMP_FAULT_KILL_IN_SAVE=n makes the n-th
// safetensors write of this process SIGKILL itself halfway through its data, so a test can
// show that a killed save leaves the previous file whole.
bool kill_this_save() {
  static int saves = 0;
  ++saves;
  const char* v = std::getenv("MOMP_FAULT_KILL_IN_SAVE");
  return v && std::atoi(v) == saves;
}

}  // namespace

void write_safetensors(const std::string& path, const std::vector<NamedTensor>& tensors,
                       const std::map<std::string, std::string>& metadata) {
  nlohmann::json header = nlohmann::json::object();
  size_t offset = 0;
  for (const auto& t : tensors) {
    MOMP_CHECK(t.values.size() == shape_numel(t.shape), "safetensors: '"
                                                            << t.name << "' has " << t.values.size()
                                                            << " values for shape " << shape_str(t.shape));
    MOMP_CHECK(!header.contains(t.name), "safetensors: '" << t.name << "' written twice");
    size_t bytes = t.values.size() * 4;
    header[t.name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  if (!metadata.empty()) header["__metadata__"] = metadata;
  std::string text = header.dump();
  while (text.size() % 8) text += ' ';  // the format pads the header to 8 bytes
  uint64_t n = text.size();

  AtomicFile file(path);
  std::ostream& out = file.stream();
  unsigned char len[8];
  for (int i = 0; i < 8; ++i) len[i] = (unsigned char)(n >> (8 * i));  // little endian
  out.write(reinterpret_cast<const char*>(len), 8);
  out.write(text.data(), (std::streamsize)text.size());
  const bool kill = kill_this_save();
  for (size_t i = 0; i < tensors.size(); ++i) {
    const auto& t = tensors[i];
    out.write(reinterpret_cast<const char*>(t.values.data()), (std::streamsize)(t.values.size() * 4));
    if (kill && i == tensors.size() / 2) {
      out.flush();
      std::raise(SIGKILL);
    }
  }
  file.commit();
}

SafetensorsFile::SafetensorsFile(const std::string& path) : path_(path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open the checkpoint");
  unsigned char len[8];
  if (!in.read(reinterpret_cast<char*>(len), 8))
    throw Error(path + ": not a safetensors file (shorter than 8 bytes)");
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | len[i];
  const auto file_size = fs::file_size(path);
  if (n > file_size - 8)
    throw Error(path + ": not a safetensors file (header length " + std::to_string(n) + " exceeds the file)");
  std::string text(n, '\0');
  in.read(text.data(), (std::streamsize)n);
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": the safetensors header is not valid JSON: " + e.what());
  }
  data_start_ = 8 + n;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__") {
      for (auto m = it.value().begin(); m != it.value().end(); ++m)
        metadata_[m.key()] = m.value().get<std::string>();
      continue;
    }
    const auto& v = it.value();
    if (v.value("dtype", "") != "F32")
      throw Error(path + ": tensor '" + it.key() + "' has dtype " + v.value("dtype", "?") +
                  ", momp reads F32 only");
    Entry e;
    e.shape = v.at("shape").get<Shape>();
    e.begin = v.at("data_offsets").at(0).get<size_t>();
    e.end = v.at("data_offsets").at(1).get<size_t>();
    if (e.end < e.begin || e.end - e.begin != shape_numel(e.shape) * 4 || data_start_ + e.end > file_size)
      throw Error(path + ": tensor '" + it.key() + "' has inconsistent offsets for shape " +
                  shape_str(e.shape));
    entries_[it.key()] = e;
  }
}

const Shape& SafetensorsFile::shape(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) throw Error(path_ + ": no tensor '" + name + "'");
  return it->second.shape;
}

std::vector<float> SafetensorsFile::read(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) throw Error(path_ + ": no tensor '" + name + "'");
  std::ifstream in(path_, std::ios::binary);
  in.seekg((std::streamoff)(data_start_ + it->second.begin));
  std::vector<float> v(shape_numel(it->second.shape));
  if (!in.read(reinterpret_cast<char*>(v.data()), (std::streamsize)(v.size() * 4)))
    throw Error(path_ + ": tensor '" + name + "' is truncated");
  return v;
}

std::vector<std::string> SafetensorsFile::names() const {
  std::vector<std::string> out;
  for (const auto& kv : entries_) out.push_back(kv.first);
  return out;
}

namespace {
std::vector<float> slice_of(const std::vector<float>& flat, const Param& p) {
  auto begin = flat.begin() + (std::ptrdiff_t)p.offset;
  return std::vector<float>(begin, begin + (std::ptrdiff_t)shape_numel(p.shape));
}
}  // namespace

void save_checkpoint(const std::string& path, const std::vector<const ParamGroup*>& groups,
                     const nlohmann::json& state, const std::vector<NamedTensor>& extra) {
  std::vector<NamedTensor> tensors;
  for (const NamedTensor& t : extra) {
    MOMP_CHECK(t.name.rfind("model.", 0) != 0 && t.name.rfind("optim.", 0) != 0,
               "save_checkpoint: extra tensor '" << t.name << "' uses a reserved prefix");
    tensors.push_back(t);
  }
  for (const ParamGroup* g : groups) {
    std::vector<float> values = g->values().to_host(), m = g->adam_m().to_host(), v = g->adam_v().to_host();
    for (const auto& p : g->params()) tensors.push_back({"model." + p->name, p->shape, slice_of(values, *p)});
    for (const auto& p : g->params())
      tensors.push_back({"optim." + g->name() + ".m." + p->name, p->shape, slice_of(m, *p)});
    for (const auto& p : g->params())
      tensors.push_back({"optim." + g->name() + ".v." + p->name, p->shape, slice_of(v, *p)});
  }
  write_safetensors(path, tensors, {{"momp", state.dump()}, {"format", "momp-checkpoint-1"}});
}

nlohmann::json load_checkpoint(const std::string& path, const std::vector<ParamGroup*>& groups,
                               bool with_optimizer) {
  SafetensorsFile file(path);
  size_t model_tensors = 0;
  for (const auto& name : file.names()) model_tensors += name.rfind("model.", 0) == 0;
  size_t expected = 0;
  for (ParamGroup* g : groups) {
    MOMP_CHECK(g->finalized(), "load_checkpoint into the unfinalized group '" << g->name() << "'");
    std::vector<float> values = g->values().to_host();
    std::vector<float> m, v;
    if (with_optimizer) {
      m = g->adam_m().to_host();
      v = g->adam_v().to_host();
    }
    auto load_into = [&](std::vector<float>& flat, const Param& p, const std::string& name) {
      if (!file.has(name))
        throw Error(path + ": missing tensor '" + name + "' (shape " + shape_str(p.shape) + ")");
      if (file.shape(name) != p.shape)
        throw Error(path + ": tensor '" + name + "' has shape " + shape_str(file.shape(name)) +
                    ", the model expects " + shape_str(p.shape));
      auto data = file.read(name);
      std::copy(data.begin(), data.end(), flat.begin() + (std::ptrdiff_t)p.offset);
    };
    for (const auto& p : g->params()) {
      ++expected;
      load_into(values, *p, "model." + p->name);
      if (with_optimizer) {
        load_into(m, *p, "optim." + g->name() + ".m." + p->name);
        load_into(v, *p, "optim." + g->name() + ".v." + p->name);
      }
    }
    g->values().copy_from_host(values);
    if (with_optimizer) {
      g->adam_m().copy_from_host(m);
      g->adam_v().copy_from_host(v);
    }
  }
  if (model_tensors != expected) {
    for (const auto& name : file.names()) {
      if (name.rfind("model.", 0) != 0) continue;
      bool known = false;
      for (ParamGroup* g : groups)
        for (const auto& p : g->params()) known = known || name == "model." + p->name;
      if (!known) throw Error(path + ": tensor '" + name + "' is not a parameter of this model");
    }
  }
  auto it = file.metadata().find("momp");
  return it == file.metadata().end() ? nlohmann::json::object() : nlohmann::json::parse(it->second);
}

void update_checkpoint_link(const std::string& link, const std::string& target) {
  fs::path l(link);
  fs::path tmp = l;
  tmp += ".tmp." + std::to_string(::getpid());
  std::error_code ec;
  fs::remove(tmp, ec);
  fs::create_symlink(fs::path(target).filename(), tmp);
  fs::rename(tmp, l);
}

}  // namespace momp
