// Attainable peaks of the device, measured with kernels/peak.cl in the same run as the
// benchmarks that are reported as % of them.
#pragma once
#include "core/device.hpp"

namespace momp {

struct DevicePeaks {
  double gflops = 0;    ///< best FP32 FMA throughput (16 float16 chains per work-item)
  double gbs = 0;       ///< best copy bandwidth (read + write) over 2 x 64 MiB buffers
  double read_gbs = 0;  ///< best read-only bandwidth over one 64 MiB buffer
};

/// Best of `repeats` timed launches of each micro-kernel (after one untimed warm-up).
DevicePeaks measure_peaks(Device& device, int repeats = 5);

}  // namespace momp
