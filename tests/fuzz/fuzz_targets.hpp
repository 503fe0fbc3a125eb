// The fuzz targets (docs/inputs.md, Fuzzing): one function per reader, run by libFuzzer
// (tests/fuzz/fuzz_main.cpp, the `fuzz` preset) and, over every seed and regression input, by
// the test suite (tests/test_inputs.cpp). Each feeds the bytes to the reader and returns "" when
// it accepted them or refused them with a ConfigError or DataError whose message names the
// file; anything else (another exception, a message naming no file) is returned as the
// problem found.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

namespace momp::fuzz {

/// A YAML experiment config: the reader's own checks, then every section a command reads
/// (model: a pose model or the back-translation evaluator, built without a device; data:,
/// training: with its stage, synth:).
std::string config(const uint8_t* data, size_t size);
/// The PT files of one split: byte 0 picks the options (skip_frames, src, gloss clean-up),
/// the rest is split at NUL bytes into .text, .gloss, .files, .skels and .prims.
std::string pt_files(const uint8_t* data, size_t size);
/// `momp score`'s inputs: byte 0 picks --gloss, the rest is split at the first NUL byte into
/// the hypothesis and the reference file; scores must be finite.
std::string score(const uint8_t* data, size_t size);

}  // namespace momp::fuzz
