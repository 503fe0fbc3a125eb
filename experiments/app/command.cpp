// Process-wide options shared by the subcommands.
#include "experiments/app/command.hpp"

#include <cstdio>

#include "core/device.hpp"

namespace momp {

GlobalOptions& global_options() {
  static GlobalOptions options;
  return options;
}

namespace {
std::shared_ptr<Device>& cli_device_slot() {
  static std::shared_ptr<Device> device;
  return device;
}
}  // namespace

std::shared_ptr<Device> cli_device(bool announce) {
  std::shared_ptr<Device>& device = cli_device_slot();
  if (!device) {
    device = Device::open(global_options().device);
    if (announce) std::fprintf(stderr, "device: %s\n", device->info().summary().c_str());
  }
  return device;
}

std::shared_ptr<Device> cli_device_unannounced() { return cli_device(false); }

void release_cli_device() { cli_device_slot().reset(); }

}  // namespace momp
