// The scratch directory that OpenCV's encoder and gnuplot write into before a file is put in
// place whole (draw.hpp).
#include <stdlib.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/error.hpp"
#include "experiments/render/draw.hpp"

namespace momp::render {

namespace fs = std::filesystem;

ScratchDir::ScratchDir(const std::string& tag) {
  std::string pattern = (fs::temp_directory_path() / ("momp-render-" + tag + "-XXXXXX")).string();
  std::vector<char> buf(pattern.begin(), pattern.end());
  buf.push_back('\0');
  MOMP_REQUIRE(::mkdtemp(buf.data()) != nullptr, Error,
               pattern << ": cannot create a scratch directory: " << std::strerror(errno));
  dir_ = buf.data();
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  fs::remove_all(dir_, ec);
}

std::string ScratchDir::path(const std::string& name) const { return (fs::path(dir_) / name).string(); }

std::string read_file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  MOMP_REQUIRE(in, Error, path << ": cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace momp::render
