// The device every test uses: opened once per test process ($MOMP_DEVICE or the first CPU).
#pragma once
#include <memory>

#include "core/device.hpp"

namespace momp::test {

inline Device& test_device() {
  static std::shared_ptr<Device> device = Device::open();
  return *device;
}

}  // namespace momp::test
