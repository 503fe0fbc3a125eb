// `momp devices`: every OpenCL platform and device with the limits that matter here.
#include <cstdio>

#include "core/device.hpp"
#include "experiments/app/command.hpp"

namespace momp {
namespace {

std::function<int()> setup_devices(CLI::App&) {
  return [] {
    auto platforms = Device::list();
    for (size_t p = 0; p < platforms.size(); ++p) {
      std::printf("platform %zu: %s\n", p, platforms[p].platform.c_str());
      if (platforms[p].devices.empty()) std::printf("  (no devices)\n");
      for (size_t d = 0; d < platforms[p].devices.size(); ++d) {
        const DeviceInfo& i = platforms[p].devices[d];
        std::printf("  device %zu:%zu  %s\n", p, d, i.name.c_str());
        std::printf("    type %s | %u compute units | max work-group %zu | %llu MiB | driver %s | %s\n",
                    i.is_cpu ? "CPU" : "accelerator", i.compute_units, i.max_work_group,
                    (unsigned long long)(i.global_mem_bytes >> 20), i.driver.c_str(), i.version.c_str());
        std::printf("    tuning %s (%s), key \"%s\"\n", i.tuning.gemm.str().c_str(), i.tuning.source.c_str(),
                    tuning_key(i).c_str());
      }
    }
    std::printf("select with --device P:D, --device <name substring>, or MOMP_DEVICE\n");
    return 0;
  };
}

MOMP_REGISTER(Command, "devices", Command{10, "List OpenCL platforms and devices", setup_devices});

}  // namespace
}  // namespace momp
