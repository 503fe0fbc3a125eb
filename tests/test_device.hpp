// The device every test uses: opened once per test process ($MOMP_DEVICE or the first CPU).
// tests/main.cpp releases it before main returns: OpenCL objects released from static
// destructors can run after the ICD loader has unloaded PoCL, a known exit-time segfault.
#pragma once
#include <memory>

#include "core/device.hpp"

namespace momp::test {

inline std::shared_ptr<Device>& test_device_slot() {
  static std::shared_ptr<Device> device;
  return device;
}

inline Device& test_device() {
  std::shared_ptr<Device>& device = test_device_slot();
  if (!device) device = Device::open();
  return *device;
}

inline void release_test_device() { test_device_slot().reset(); }

}  // namespace momp::test
