// Attainable peaks of the device, measured with kernels/peak.cl in the same run as the
// benchmarks that are reported as % of them.
#pragma once
#include "core/device.hpp"

namespace momp {

struct DevicePeaks {
  double gflops = 0;    ///< best FP32 FMA throughput (fma_peak at the device's native width)
  double gbs = 0;       ///< best copy bandwidth (read + write) over 2 x 64 MiB buffers
  double read_gbs = 0;  ///< best read-only bandwidth over one 64 MiB buffer
};

/// fma_peak's shape for a device: chains of its native float vector width
/// (CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT; 8 on AVX2, 16 on AVX-512), 16 chains of float16 and 12
/// of a narrower one (16 ymm registers hold 12 chains with a and b). Widths other than 4, 8 or
/// 16 round to the nearest of them.
struct FmaPeakShape {
  int vector_width = 16, chains = 16;
  KernelOptions options() const;
  /// FLOPs of one work-item over `iters` rounds.
  double flops_per_item(unsigned iters) const { return 2.0 * chains * vector_width * iters; }
};
FmaPeakShape fma_peak_shape(int native_vector_width);
FmaPeakShape fma_peak_shape(const Device& device);

/// Best of `repeats` timed launches of each micro-kernel (after one untimed warm-up).
DevicePeaks measure_peaks(Device& device, int repeats = 5);

}  // namespace momp
