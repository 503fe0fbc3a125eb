#include "experiments/bench/peak.hpp"

#include <algorithm>
#include <chrono>
#include <functional>

#include "core/tensor.hpp"

namespace momp {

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
    Kernel k = device.kernel("peak", "fma_peak");
    double s = best_seconds([&] { k.launch(Range(items), Range(64), iters, 0.999f, 0.001f, out); });
    p.gflops = 2.0 * 16 * 16 * (double)iters * items / s * 1e-9;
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
