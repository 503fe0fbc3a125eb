// The source tree this build came from (generated into one file, cmake/source_dir.cpp.in, so
// no compile command carries the path and ccache hits across clones). For the benchmark's
// commit line and tests that read configs/.
#pragma once
#include <string>

namespace momp {
const char* source_dir();
/// `git describe --always --dirty` of source_dir() at run time, "unknown" outside a checkout.
std::string source_commit();
}  // namespace momp
