// Process-wide options shared by the subcommands.
#include "experiments/cli/command.hpp"

#include <cstdio>

#include "core/device.hpp"

namespace momp {

GlobalOptions& global_options() {
  static GlobalOptions options;
  return options;
}

std::shared_ptr<Device> cli_device() {
  static std::shared_ptr<Device> device;
  if (!device) {
    device = Device::open(global_options().device);
    std::fprintf(stderr, "device: %s\n", device->info().summary().c_str());
  }
  return device;
}

}  // namespace momp
