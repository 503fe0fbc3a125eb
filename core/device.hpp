// The OpenCL device: discovery, context and in-order queue, the program cache, the buffer pool,
// explicit host<->device copies, kernel launches, and counters that benchmarks read.
// Nothing here assumes the device is a CPU: PoCL is only the default choice.
#pragma once
#include <CL/cl.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/gemm_tuning.hpp"

namespace momp {

/// "CL_INVALID_VALUE" for -30, etc.
const char* cl_error_name(cl_int code);
void throw_cl_error(const char* call, cl_int code, const char* file, int line);

}  // namespace momp

/// MOMP_CL_CHECK(clFinish(q)): throws DeviceError naming the call and the CL_* code.
#define MOMP_CL_CHECK(call)                                                                          \
  do {                                                                                               \
    cl_int momp_cl_err_ = (call);                                                                    \
    if (momp_cl_err_ != CL_SUCCESS) ::momp::throw_cl_error(#call, momp_cl_err_, __FILE__, __LINE__); \
  } while (0)

namespace momp {

/// `-D` definitions for a kernel build; the text is part of the program-cache key.
class KernelOptions {
 public:
  KernelOptions& def(const std::string& name, long value);
  KernelOptions& def(const std::string& name, const std::string& value);
  KernelOptions& def(const std::string& name) { return def(name, std::string("1")); }
  const std::string& str() const { return text_; }

 private:
  std::string text_;
};

struct DeviceInfo {
  std::string platform, name, vendor, driver, version;
  bool is_cpu = false;
  unsigned compute_units = 0;
  size_t max_work_group = 0;
  uint64_t global_mem_bytes = 0;
  uint64_t local_mem_bytes = 0;  ///< per work-group (PoCL: 512 KB; OpenCL 1.2 promises 32 KB)
  bool fp64 = false, fp16 = false;
  /// The kernels' tuning for this device and where it came from (core/gemm_tuning.hpp).
  DeviceTuning tuning;
  /// One line for logs, benchmark rows and result signatures, the tuning included.
  std::string summary() const;
};

/// Counters of work that costs time; benchmarks read differences of these.
struct DeviceCounters {
  uint64_t launches = 0;
  uint64_t host_syncs = 0;  ///< clFinish and blocking copies
  uint64_t copies_to_device = 0, copies_to_host = 0;
  uint64_t bytes_to_device = 0, bytes_to_host = 0;
  uint64_t buffer_allocations = 0;  ///< real clCreateBuffer calls
  uint64_t pool_reuses = 0;         ///< allocations served from the pool
  uint64_t program_builds = 0, program_cache_hits = 0;
  /// Arithmetic of the products launched: 2 M N K per GEMM, 4 B H Tq Tk Dh per attention
  /// forward (half that when causal) and twice the forward's per attention backward.
  uint64_t flops = 0;
  /// Bytes of the GEMMs' B operands (4 K N per distinct matrix): in a decoding step, whose
  /// GEMMs are its Linears, the weights it reads.
  uint64_t gemm_b_bytes = 0;
};

/// Launches of one kernel (or of fills) in a profile, with their summed device time.
struct ProfileEntry {
  std::string what;
  uint64_t launches = 0;
  double ms = 0;
};

/// The counts between two readings of Device::counters() (now minus before, field by field).
DeviceCounters counters_since(const DeviceCounters& now, const DeviceCounters& before);

class Device;
class FrozenWeights;

/// Device memory owned by a shared_ptr; returns itself to the device's pool when released.
/// Reuse while queued kernels still use it is safe because the queue is in-order.
class Storage {
 public:
  Storage(std::shared_ptr<Device> device, cl_mem mem, size_t bytes)
      : device_(std::move(device)), mem_(mem), bytes_(bytes) {}
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
  cl_mem mem() const { return mem_; }
  size_t bytes() const { return bytes_; }
  Device& device() const { return *device_; }

 private:
  std::shared_ptr<Device> device_;
  cl_mem mem_;
  size_t bytes_;
};

/// A 1-3 dimensional launch range.
struct Range {
  size_t dims = 1;
  size_t size[3] = {1, 1, 1};
  Range(size_t x) : dims(1), size{x, 1, 1} {}
  Range(size_t x, size_t y) : dims(2), size{x, y, 1} {}
  Range(size_t x, size_t y, size_t z) : dims(3), size{x, y, z} {}
};

inline size_t round_up(size_t n, size_t multiple) { return (n + multiple - 1) / multiple * multiple; }

void set_kernel_arg(cl_kernel k, cl_uint& index, int value);
void set_kernel_arg(cl_kernel k, cl_uint& index, unsigned value);
void set_kernel_arg(cl_kernel k, cl_uint& index, float value);
void set_kernel_arg(cl_kernel k, cl_uint& index, uint64_t value);
void set_kernel_arg(cl_kernel k, cl_uint& index, cl_mem value);

/// A built kernel. launch() sets every argument then enqueues; it never waits.
/// Tensor arguments go in as (buffer, ulong element offset) pairs (core/tensor.hpp).
class Kernel {
 public:
  Kernel() = default;
  Kernel(Device* device, cl_kernel kernel, std::string name)
      : device_(device), kernel_(kernel), name_(std::move(name)) {}

  template <class... Args>
  void launch(Range global, Range local, const Args&... args) const {
    cl_uint index = 0;
    (set_kernel_arg(kernel_, index, args), ...);
    enqueue(global, local);
  }
  const std::string& name() const { return name_; }
  bool valid() const { return kernel_ != nullptr; }
  /// CL_KERNEL_WORK_GROUP_SIZE for this device.
  size_t max_work_group() const;

 private:
  void enqueue(Range global, Range local) const;
  Device* device_ = nullptr;
  cl_kernel kernel_ = nullptr;
  std::string name_;
};

struct PlatformListing {
  std::string platform;
  std::vector<DeviceInfo> devices;
};

class Device : public std::enable_shared_from_this<Device> {
 public:
  /// Opens a device from `spec`: "" ($MOMP_DEVICE, else the first CPU device, else the first
  /// device), "P:D" indices, or a case-insensitive substring of the platform or device name.
  /// No platform at all: DeviceError saying how to install PoCL.
  static std::shared_ptr<Device> open(const std::string& spec = "");
  static std::vector<PlatformListing> list();

  Device(cl_platform_id platform, cl_device_id device);
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  const DeviceInfo& info() const { return info_; }
  /// Replaces the tuning found when the device was opened (`momp tune` measuring candidates,
  /// tests); ConfigError when a value is out of range. Kernels built afterwards use it.
  void set_tuning(const GemmTuning& gemm, const std::string& source);
  cl_context context() const { return context_; }
  cl_command_queue queue() const { return queue_; }
  cl_device_id id() const { return device_; }

  /// Kernel `kernel` from program kernels/<program>.cl built with `options`. Built once per
  /// (source hash, options) and cached here; a build failure throws BuildError with the log.
  Kernel kernel(const std::string& program, const std::string& kernel, const KernelOptions& options = {});

  /// Device memory of at least `bytes`, from the size-bucketed pool when possible.
  std::shared_ptr<Storage> allocate(size_t bytes);
  /// Transfers of `bytes` bytes at byte offsets. Each range [offset, offset + bytes) must lie
  /// inside its buffer (Storage::bytes()), else Error naming the call, the offset, the size and
  /// the buffer's size, before anything is enqueued. write and read block; copy and fill don't.
  void write(const Storage& dst, size_t offset_bytes, size_t bytes, const void* src);
  void read(const Storage& src, size_t offset_bytes, size_t bytes, void* dst);
  void copy(const Storage& src, size_t src_offset, const Storage& dst, size_t dst_offset, size_t bytes);
  /// Sets `bytes / 4` floats to `value` on the device (no host wait); offset and size must be
  /// multiples of 4.
  void fill(const Storage& dst, size_t offset_bytes, size_t bytes, float value);
  /// Waits for all queued work (a host synchronisation, counted).
  void finish();

  /// Device-side time in ms between two markers enqueued around some work (profiling queue).
  cl_event marker();
  double elapsed_ms(cl_event start, cl_event end);

  DeviceCounters& counters() { return counters_; }
  size_t pooled_bytes() const;
  void empty_pool();
  /// Device memory held now (buffers in use plus the pool) and its high-water mark.
  size_t held_bytes() const;
  size_t peak_held_bytes() const;

  /// While on, every launch and fill records an event, so take_profile() can sum the device
  /// time per kernel (`momp bench train|decode --profile`). Off by default: an event per
  /// launch costs host time.
  void set_profiling(bool on);
  bool profiling() const { return profiling_; }
  /// The next launch's name in the profile, in more detail than its kernel name (a GEMM's
  /// shape); ignored when profiling is off.
  void label_next_launch(std::string label);
  /// Waits for the queue, then sums the recorded launches by name, longest first, and
  /// forgets them.
  std::vector<ProfileEntry> take_profile();

  /// The decode's frozen weights (core/gemm.hpp), or nullptr outside a decode.
  FrozenWeights* frozen_weights() const { return frozen_weights_; }

 private:
  friend class FrozenWeights;
  friend class Storage;
  friend class Kernel;
  void release(cl_mem mem, size_t bytes);

  cl_platform_id platform_;
  cl_device_id device_;
  cl_context context_ = nullptr;
  cl_command_queue queue_ = nullptr;
  DeviceInfo info_;
  DeviceCounters counters_;

  mutable std::mutex mutex_;
  std::map<std::string, cl_program> programs_;
  std::map<std::string, cl_kernel> kernels_;
  std::multimap<size_t, cl_mem> pool_;
  size_t held_bytes_ = 0, peak_held_bytes_ = 0;
  int debug_level_ = 0;

  void record_launch(const std::string& name, cl_event event);
  bool profiling_ = false;
  std::string next_label_;
  std::vector<std::pair<std::string, cl_event>> profile_events_;
  FrozenWeights* frozen_weights_ = nullptr;
};

/// MOMP_DEBUG as an integer (0 when unset).
int debug_level();

}  // namespace momp
