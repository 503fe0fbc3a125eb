// `momp` subcommands register themselves from their own files:
//   MOMP_REGISTER(momp::Command, "score", {80, "Score hypotheses against references", setup_score});
// `setup` adds the subcommand's options to `sub` and returns the function that runs it (its
// return value is the exit code). `order` places the command in `momp --help`.
#pragma once
#include <functional>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "core/registry.hpp"

namespace momp {

class Device;

struct Command {
  int order;
  std::string summary;
  std::function<std::function<int()>(CLI::App& sub)> setup;
};

/// Options every subcommand sees (set on the top-level `momp` app).
struct GlobalOptions {
  std::string device;  ///< --device (else MOMP_DEVICE, else the first PoCL/CPU device)
};
GlobalOptions& global_options();

/// Opens the device chosen by --device / MOMP_DEVICE once per process. `announce` prints its
/// report line to stderr; the commands whose own output records the device (bench, tune,
/// train, reproduce) pass false, so a `2>&1` log has the line once.
std::shared_ptr<Device> cli_device(bool announce = true);
/// cli_device(false), as a DeviceOpener for the benchmarks.
std::shared_ptr<Device> cli_device_unannounced();

/// Releases the CLI device; main() calls it before returning, because OpenCL objects released
/// from static destructors may outlive the ICD loader's PoCL and crash at exit.
void release_cli_device();

}  // namespace momp
