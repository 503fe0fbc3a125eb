#include <cstdio>
#include <string>

#include "core/source_dir.hpp"

namespace momp {

std::string source_commit() {
  std::string cmd =
      std::string("git -C '") + source_dir() + "' describe --always --dirty --abbrev=12 2>/dev/null";
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[128];
    while (fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out.empty() ? "unknown" : out;
}

}  // namespace momp
