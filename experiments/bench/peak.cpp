#include "experiments/bench/peak.hpp"

#include <algorithm>
#include <chrono>
#include <functional>

#include "core/tensor.hpp"

namespace momp {

KernelOptions FmaPeakShape::options() const {
  KernelOptions o;
  o.def("VW", (long)vector_width).def("PEAK_CHAINS", (long)chains);
  return o;
}

FmaPeakShape fma_peak_shape(int native_vector_width) {
  FmaPeakShape s;
  s.vector_width = native_vector_width >= 12 ? 16 : native_vector_width >= 6 ? 8 : 4;
  s.chains = s.vector_width == 16 ? 16 : 12;
  return s;
}

FmaPeakShape fma_peak_shape(const Device& device) {
  cl_uint width = 0;
  if (clGetDeviceInfo(device.id(), CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT, sizeof(width), &width, nullptr) !=
      CL_SUCCESS)
    width = 16;
  return fma_peak_shape((int)width);
}

DevicePeaks measure_peaks(Device& device, int repeats) {
  using clock = std::chrono::steady_clock;
  auto best_seconds = [&](const std::function<void()>& launch) {
    launch();
    device.finish();
    double best = 1e30;
    for (int i = 0; i < repeats; ++i) {
      auto t0 = clock::now();
      launch();
      device.finish();
      best = std::min(best, std::chrono::duration<double>(clock::now() - t0).count());
    }
    return best;
  };
  DevicePeaks p;
  {
    const size_t items = 4096;
    const unsigned iters = 2048;
    Tensor out = Tensor::empty(device, {items});
    const FmaPeakShape shape = fma_peak_shape(device);
    Kernel k = device.kernel("peak", "fma_peak", shape.options());
    double s = best_seconds([&] { k.launch(Range(items), Range(64), iters, 0.999f, 0.001f, out); });
    p.gflops = shape.flops_per_item(iters) * items / s * 1e-9;
  }
  {
    const size_t n16 = size_t(1) << 20;  // 2^20 float16 = 64 MiB per buffer
    const unsigned chunk = 64;
    Tensor x = Tensor::zeros(device, {n16 * 16}), y = Tensor::empty(device, {n16 * 16});
    Kernel k = device.kernel("peak", "copy_peak");
    double s = best_seconds([&] { k.launch(Range(n16 / chunk), Range(64), (unsigned)n16, chunk, x, y); });
    p.gbs = 2.0 * 64.0 * (double)n16 / s * 1e-9;
    Tensor sums = Tensor::empty(device, {n16 / chunk});
    Kernel r = device.kernel("peak", "read_peak");
    s = best_seconds([&] { r.launch(Range(n16 / chunk), Range(64), (unsigned)n16, chunk, x, sums); });
    p.read_gbs = 64.0 * (double)n16 / s * 1e-9;
  }
  return p;
}

}  // namespace momp
