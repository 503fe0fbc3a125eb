#include "core/device.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/kernel_source.hpp"

namespace momp {

DeviceCounters counters_since(const DeviceCounters& now, const DeviceCounters& before) {
  DeviceCounters d;
  d.launches = now.launches - before.launches;
  d.host_syncs = now.host_syncs - before.host_syncs;
  d.copies_to_device = now.copies_to_device - before.copies_to_device;
  d.copies_to_host = now.copies_to_host - before.copies_to_host;
  d.bytes_to_device = now.bytes_to_device - before.bytes_to_device;
  d.bytes_to_host = now.bytes_to_host - before.bytes_to_host;
  d.buffer_allocations = now.buffer_allocations - before.buffer_allocations;
  d.pool_reuses = now.pool_reuses - before.pool_reuses;
  d.program_builds = now.program_builds - before.program_builds;
  d.program_cache_hits = now.program_cache_hits - before.program_cache_hits;
  d.flops = now.flops - before.flops;
  d.gemm_b_bytes = now.gemm_b_bytes - before.gemm_b_bytes;
  return d;
}

// A list of cases, not code to reflow (clang-format 14 does not settle on one layout for it).
// clang-format off
const char* cl_error_name(cl_int code) {
  switch (code) {
#define MOMP_CL_CASE(x) \
  case x:               \
    return #x;
    MOMP_CL_CASE(CL_SUCCESS) MOMP_CL_CASE(CL_DEVICE_NOT_FOUND) MOMP_CL_CASE(CL_DEVICE_NOT_AVAILABLE)
    MOMP_CL_CASE(CL_COMPILER_NOT_AVAILABLE) MOMP_CL_CASE(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    MOMP_CL_CASE(CL_OUT_OF_RESOURCES) MOMP_CL_CASE(CL_OUT_OF_HOST_MEMORY)
    MOMP_CL_CASE(CL_PROFILING_INFO_NOT_AVAILABLE) MOMP_CL_CASE(CL_MEM_COPY_OVERLAP)
    MOMP_CL_CASE(CL_BUILD_PROGRAM_FAILURE) MOMP_CL_CASE(CL_MAP_FAILURE)
    MOMP_CL_CASE(CL_MISALIGNED_SUB_BUFFER_OFFSET)
    MOMP_CL_CASE(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
    MOMP_CL_CASE(CL_COMPILE_PROGRAM_FAILURE) MOMP_CL_CASE(CL_LINK_PROGRAM_FAILURE)
    MOMP_CL_CASE(CL_INVALID_VALUE) MOMP_CL_CASE(CL_INVALID_DEVICE_TYPE)
    MOMP_CL_CASE(CL_INVALID_PLATFORM) MOMP_CL_CASE(CL_INVALID_DEVICE) MOMP_CL_CASE(CL_INVALID_CONTEXT)
    MOMP_CL_CASE(CL_INVALID_QUEUE_PROPERTIES) MOMP_CL_CASE(CL_INVALID_COMMAND_QUEUE)
    MOMP_CL_CASE(CL_INVALID_HOST_PTR) MOMP_CL_CASE(CL_INVALID_MEM_OBJECT)
    MOMP_CL_CASE(CL_INVALID_BINARY) MOMP_CL_CASE(CL_INVALID_BUILD_OPTIONS)
    MOMP_CL_CASE(CL_INVALID_PROGRAM) MOMP_CL_CASE(CL_INVALID_PROGRAM_EXECUTABLE)
    MOMP_CL_CASE(CL_INVALID_KERNEL_NAME) MOMP_CL_CASE(CL_INVALID_KERNEL_DEFINITION)
    MOMP_CL_CASE(CL_INVALID_KERNEL) MOMP_CL_CASE(CL_INVALID_ARG_INDEX)
    MOMP_CL_CASE(CL_INVALID_ARG_VALUE) MOMP_CL_CASE(CL_INVALID_ARG_SIZE)
    MOMP_CL_CASE(CL_INVALID_KERNEL_ARGS) MOMP_CL_CASE(CL_INVALID_WORK_DIMENSION)
    MOMP_CL_CASE(CL_INVALID_WORK_GROUP_SIZE) MOMP_CL_CASE(CL_INVALID_WORK_ITEM_SIZE)
    MOMP_CL_CASE(CL_INVALID_GLOBAL_OFFSET) MOMP_CL_CASE(CL_INVALID_EVENT_WAIT_LIST)
    MOMP_CL_CASE(CL_INVALID_EVENT) MOMP_CL_CASE(CL_INVALID_OPERATION)
    MOMP_CL_CASE(CL_INVALID_BUFFER_SIZE) MOMP_CL_CASE(CL_INVALID_GLOBAL_WORK_SIZE)
#undef MOMP_CL_CASE
    case -1001:
      return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
      return "CL_UNKNOWN_ERROR";
  }
}
// clang-format on

void throw_cl_error(const char* call, cl_int code, const char* file, int line) {
  std::ostringstream os;
  os << "OpenCL call " << call << " failed: " << cl_error_name(code) << " (" << code << ") at " << file << ":"
     << line;
  throw DeviceError(os.str(), code);
}

int debug_level() {
  const char* v = std::getenv("MOMP_DEBUG");
  return v ? std::atoi(v) : 0;
}

KernelOptions& KernelOptions::def(const std::string& name, long value) {
  return def(name, std::to_string(value));
}
KernelOptions& KernelOptions::def(const std::string& name, const std::string& value) {
  text_ += (text_.empty() ? "" : " ") + std::string("-D") + name + "=" + value;
  return *this;
}

std::string DeviceInfo::summary() const {
  std::ostringstream os;
  os << name << " | " << platform << " | driver " << driver << " | " << compute_units
     << " CUs | max work-group " << max_work_group << " | " << (global_mem_bytes >> 20) << " MiB | fp64 "
     << (fp64 ? "yes" : "no") << " | fp16 " << (fp16 ? "yes" : "no") << " | " << tuning.gemm.str() << " ("
     << tuning.source << ")";
  return os.str();
}

// ---- arguments and launches ----

void set_kernel_arg(cl_kernel k, cl_uint& index, int value) {
  cl_int v = value;
  MOMP_CL_CHECK(clSetKernelArg(k, index++, sizeof(v), &v));
}
void set_kernel_arg(cl_kernel k, cl_uint& index, unsigned value) {
  cl_uint v = value;
  MOMP_CL_CHECK(clSetKernelArg(k, index++, sizeof(v), &v));
}
void set_kernel_arg(cl_kernel k, cl_uint& index, float value) {
  cl_float v = value;
  MOMP_CL_CHECK(clSetKernelArg(k, index++, sizeof(v), &v));
}
void set_kernel_arg(cl_kernel k, cl_uint& index, uint64_t value) {
  cl_ulong v = value;
  MOMP_CL_CHECK(clSetKernelArg(k, index++, sizeof(v), &v));
}
void set_kernel_arg(cl_kernel k, cl_uint& index, cl_mem value) {
  MOMP_CL_CHECK(clSetKernelArg(k, index++, sizeof(cl_mem), &value));
}

void Kernel::enqueue(Range global, Range local) const {
  MOMP_CHECK(kernel_, "launch of an empty Kernel");
  MOMP_CHECK(global.dims == local.dims,
             "kernel " << name_ << ": global and local ranges differ in dimensions");
  size_t g[3], l[3];
  for (size_t d = 0; d < global.dims; ++d) {
    l[d] = local.size[d];
    g[d] = round_up(global.size[d], l[d]);  // kernels bounds-check the rounded-up tail
  }
  cl_event event = nullptr;
  cl_int err = clEnqueueNDRangeKernel(device_->queue(), kernel_, (cl_uint)global.dims, nullptr, g, l, 0,
                                      nullptr, device_->profiling_ ? &event : nullptr);
  if (err != CL_SUCCESS) {
    std::ostringstream os;
    os << "clEnqueueNDRangeKernel(" << name_ << ", global";
    for (size_t d = 0; d < global.dims; ++d) os << (d ? "x" : " ") << g[d];
    os << ", local";
    for (size_t d = 0; d < global.dims; ++d) os << (d ? "x" : " ") << l[d];
    os << ") failed: " << cl_error_name(err) << " (" << err << ")";
    throw DeviceError(os.str(), err);
  }
  ++device_->counters_.launches;
  if (event) device_->record_launch(name_, event);
}

size_t Kernel::max_work_group() const {
  size_t wg = 0;
  MOMP_CL_CHECK(
      clGetKernelWorkGroupInfo(kernel_, device_->id(), CL_KERNEL_WORK_GROUP_SIZE, sizeof(wg), &wg, nullptr));
  return wg;
}

// ---- discovery ----

namespace {

std::string platform_string(cl_platform_id p, cl_platform_info what) {
  size_t n = 0;
  MOMP_CL_CHECK(clGetPlatformInfo(p, what, 0, nullptr, &n));
  std::string s(n, '\0');
  MOMP_CL_CHECK(clGetPlatformInfo(p, what, n, s.data(), nullptr));
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

std::string device_string(cl_device_id d, cl_device_info what) {
  size_t n = 0;
  MOMP_CL_CHECK(clGetDeviceInfo(d, what, 0, nullptr, &n));
  std::string s(n, '\0');
  MOMP_CL_CHECK(clGetDeviceInfo(d, what, n, s.data(), nullptr));
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

template <class T>
T device_value(cl_device_id d, cl_device_info what) {
  T v{};
  MOMP_CL_CHECK(clGetDeviceInfo(d, what, sizeof(T), &v, nullptr));
  return v;
}

DeviceInfo query_info(cl_platform_id p, cl_device_id d) {
  DeviceInfo info;
  info.platform = platform_string(p, CL_PLATFORM_NAME);
  info.name = device_string(d, CL_DEVICE_NAME);
  info.vendor = device_string(d, CL_DEVICE_VENDOR);
  info.driver = device_string(d, CL_DRIVER_VERSION);
  info.version = device_string(d, CL_DEVICE_VERSION);
  info.is_cpu = (device_value<cl_device_type>(d, CL_DEVICE_TYPE) & CL_DEVICE_TYPE_CPU) != 0;
  info.compute_units = device_value<cl_uint>(d, CL_DEVICE_MAX_COMPUTE_UNITS);
  info.max_work_group = device_value<size_t>(d, CL_DEVICE_MAX_WORK_GROUP_SIZE);
  info.global_mem_bytes = device_value<cl_ulong>(d, CL_DEVICE_GLOBAL_MEM_SIZE);
  info.local_mem_bytes = device_value<cl_ulong>(d, CL_DEVICE_LOCAL_MEM_SIZE);
  std::string ext = device_string(d, CL_DEVICE_EXTENSIONS);
  info.fp64 = ext.find("cl_khr_fp64") != std::string::npos;
  info.fp16 = ext.find("cl_khr_fp16") != std::string::npos;
  // The tuning belongs to the device: a bad tuning file fails here, before any context exists.
  info.tuning = resolve_tuning(info);
  return info;
}

const char* kInstallHint =
    "no OpenCL platform found. Install an OpenCL driver; for the CPU on Debian/Ubuntu: "
    "apt-get install pocl-opencl-icd ocl-icd-libopencl1 (then `momp devices` lists it)";

std::vector<cl_platform_id> platforms() {
  cl_uint n = 0;
  cl_int err = clGetPlatformIDs(0, nullptr, &n);
  if (err == -1001 /*CL_PLATFORM_NOT_FOUND_KHR*/ || (err == CL_SUCCESS && n == 0))
    throw DeviceError(kInstallHint, err);
  MOMP_CL_CHECK(err);
  std::vector<cl_platform_id> ids(n);
  MOMP_CL_CHECK(clGetPlatformIDs(n, ids.data(), nullptr));
  return ids;
}

std::vector<cl_device_id> devices_of(cl_platform_id p) {
  cl_uint n = 0;
  cl_int err = clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, 0, nullptr, &n);
  if (err == CL_DEVICE_NOT_FOUND || n == 0) return {};
  MOMP_CL_CHECK(err);
  std::vector<cl_device_id> ids(n);
  MOMP_CL_CHECK(clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, n, ids.data(), nullptr));
  return ids;
}

std::string lower(std::string s) {
  for (auto& c : s) c = (char)std::tolower((unsigned char)c);
  return s;
}

}  // namespace

std::vector<PlatformListing> Device::list() {
  std::vector<PlatformListing> out;
  for (cl_platform_id p : platforms()) {
    PlatformListing pl{platform_string(p, CL_PLATFORM_NAME), {}};
    for (cl_device_id d : devices_of(p)) pl.devices.push_back(query_info(p, d));
    out.push_back(std::move(pl));
  }
  return out;
}

std::shared_ptr<Device> Device::open(const std::string& requested) {
  std::string spec = requested;
  if (spec.empty())
    if (const char* env = std::getenv("MOMP_DEVICE")) spec = env;
  auto plats = platforms();
  std::vector<std::pair<cl_platform_id, cl_device_id>> all;
  for (auto p : plats)
    for (auto d : devices_of(p)) all.emplace_back(p, d);
  if (all.empty()) throw DeviceError(kInstallHint, CL_DEVICE_NOT_FOUND);

  if (spec.empty()) {
    for (auto& [p, d] : all)
      if (query_info(p, d).is_cpu) return std::make_shared<Device>(p, d);
    return std::make_shared<Device>(all[0].first, all[0].second);
  }
  // "P:D" indices.
  auto colon = spec.find(':');
  if (colon != std::string::npos && colon > 0 && std::all_of(spec.begin(), spec.end(), [](char c) {
        return std::isdigit((unsigned char)c) || c == ':';
      })) {
    size_t pi = std::stoul(spec.substr(0, colon)), di = std::stoul(spec.substr(colon + 1));
    if (pi >= plats.size())
      throw DeviceError("device '" + spec + "': no platform " + std::to_string(pi) + " (see `momp devices`)",
                        CL_INVALID_PLATFORM);
    auto devs = devices_of(plats[pi]);
    if (di >= devs.size())
      throw DeviceError("device '" + spec + "': platform " + std::to_string(pi) + " has no device " +
                            std::to_string(di) + " (see `momp devices`)",
                        CL_DEVICE_NOT_FOUND);
    return std::make_shared<Device>(plats[pi], devs[di]);
  }
  std::string want = lower(spec);
  for (auto& [p, d] : all) {
    DeviceInfo info = query_info(p, d);
    if (lower(info.platform).find(want) != std::string::npos ||
        lower(info.name).find(want) != std::string::npos ||
        (want == "pocl" && lower(info.platform).find("portable computing language") != std::string::npos))
      return std::make_shared<Device>(p, d);
  }
  throw DeviceError("no OpenCL device matches '" + spec + "' (see `momp devices`)", CL_DEVICE_NOT_FOUND);
}

Device::Device(cl_platform_id platform, cl_device_id device)
    : platform_(platform), device_(device), debug_level_(debug_level()) {
  info_ = query_info(platform, device);
  cl_int err = CL_SUCCESS;
  cl_context_properties props[] = {CL_CONTEXT_PLATFORM, (cl_context_properties)platform, 0};
  context_ = clCreateContext(props, 1, &device_, nullptr, nullptr, &err);
  MOMP_CL_CHECK(err);
  // In-order queue with profiling, so benchmarks can read device time from markers.
  queue_ = clCreateCommandQueue(context_, device_, CL_QUEUE_PROFILING_ENABLE, &err);
  if (err != CL_SUCCESS) clReleaseContext(context_);
  MOMP_CL_CHECK(err);
}

void Device::set_tuning(const GemmTuning& gemm, const std::string& source) {
  validate(gemm, "tuning " + source);
  info_.tuning = DeviceTuning{gemm, source};
}

// Destructors log and never throw.
Device::~Device() {
  if (queue_) clFinish(queue_);
  for (auto& kv : profile_events_) clReleaseEvent(kv.second);
  for (auto& kv : pool_) clReleaseMemObject(kv.second);
  for (auto& kv : kernels_) clReleaseKernel(kv.second);
  for (auto& kv : programs_) clReleaseProgram(kv.second);
  if (queue_) clReleaseCommandQueue(queue_);
  if (context_) clReleaseContext(context_);
}

// ---- program cache ----

Kernel Device::kernel(const std::string& program, const std::string& kernel_name,
                      const KernelOptions& options) {
  const KernelSource& src = kernel_source(program);
  std::string build_options = "-cl-std=CL1.2";
  if (!options.str().empty()) build_options += " " + options.str();
  std::ostringstream key_os;
  key_os << program << "#" << std::hex << src.hash << "#" << build_options;
  const std::string program_key = key_os.str();
  const std::string kernel_key = program_key + "#" + kernel_name;

  std::lock_guard<std::mutex> lock(mutex_);
  if (auto it = kernels_.find(kernel_key); it != kernels_.end()) {
    ++counters_.program_cache_hits;
    return Kernel(this, it->second, kernel_name);
  }
  cl_program prog = nullptr;
  if (auto it = programs_.find(program_key); it != programs_.end()) {
    ++counters_.program_cache_hits;
    prog = it->second;
  } else {
    auto t0 = std::chrono::steady_clock::now();
    const char* text = src.text.c_str();
    size_t len = src.text.size();
    cl_int err = CL_SUCCESS;
    prog = clCreateProgramWithSource(context_, 1, &text, &len, &err);
    MOMP_CL_CHECK(err);
    err = clBuildProgram(prog, 1, &device_, build_options.c_str(), nullptr, nullptr);
    if (debug_level_ >= 2) {
      std::string path = "momp_kernel_" + program + ".cl";
      std::ofstream(path) << "// options: " << build_options << "\n" << src.text;
      std::fprintf(stderr, "[momp] wrote %s\n", path.c_str());
    }
    if (err != CL_SUCCESS) {
      size_t n = 0;
      clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, 0, nullptr, &n);
      std::string log(n, '\0');
      clGetProgramBuildInfo(prog, device_, CL_PROGRAM_BUILD_LOG, n, log.data(), nullptr);
      clReleaseProgram(prog);
      throw BuildError(program, build_options, log + "\n(" + cl_error_name(err) + ")");
    }
    programs_.emplace(program_key, prog);
    ++counters_.program_builds;
    if (debug_level_ >= 1) {
      double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "[momp] compiled %s [%s] in %.1f ms\n", program.c_str(), build_options.c_str(),
                   ms);
    }
  }
  cl_int err = CL_SUCCESS;
  cl_kernel k = clCreateKernel(prog, kernel_name.c_str(), &err);
  if (err != CL_SUCCESS)
    throw DeviceError(
        "clCreateKernel(" + program + ".cl, '" + kernel_name + "') failed: " + cl_error_name(err), err);
  kernels_.emplace(kernel_key, k);
  return Kernel(this, k, kernel_name);
}

// ---- memory ----

namespace {
// Buckets of 2^k * {1, 1.25, 1.5, 1.75}: bounded waste (< 25%) and steady-state reuse even when
// batch shapes vary a little between steps.
size_t bucket_bytes(size_t bytes) {
  if (bytes <= 256) return 256;
  size_t p = 256;
  while (p * 2 <= bytes) p *= 2;
  size_t step = p / 4;
  return round_up(bytes, step);
}
}  // namespace

std::shared_ptr<Storage> Device::allocate(size_t bytes) {
  size_t cap = bucket_bytes(std::max<size_t>(bytes, 4));
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // The bucket itself, else the smallest pooled buffer up to twice its size: a trainer's
    // batches vary in length, so without the larger ones the pool would keep a buffer of every
    // size a run ever needed (the small reproduce runs grew to 6 GB that way).
    auto it = pool_.lower_bound(cap);
    if (it != pool_.end() && it->first <= 2 * cap) {
      const size_t got = it->first;
      cl_mem m = it->second;
      pool_.erase(it);
      ++counters_.pool_reuses;
      return std::make_shared<Storage>(shared_from_this(), m, got);
    }
  }
  cl_int err = CL_SUCCESS;
  cl_mem m = clCreateBuffer(context_, CL_MEM_READ_WRITE, cap, nullptr, &err);
  if (err == CL_MEM_OBJECT_ALLOCATION_FAILURE || err == CL_OUT_OF_RESOURCES) {
    empty_pool();  // give pooled memory back, then try once more
    m = clCreateBuffer(context_, CL_MEM_READ_WRITE, cap, nullptr, &err);
  }
  if (err != CL_SUCCESS) {
    std::ostringstream os;
    os << "clCreateBuffer(" << cap << " bytes) failed: " << cl_error_name(err) << "; pooled bytes "
       << pooled_bytes();
    throw DeviceError(os.str(), err);
  }
  ++counters_.buffer_allocations;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    held_bytes_ += cap;
    peak_held_bytes_ = std::max(peak_held_bytes_, held_bytes_);
  }
  return std::make_shared<Storage>(shared_from_this(), m, cap);
}

void Device::release(cl_mem mem, size_t bytes) {
  std::lock_guard<std::mutex> lock(mutex_);
  pool_.emplace(bytes, mem);
}

size_t Device::pooled_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t total = 0;
  for (auto& kv : pool_) total += kv.first;
  return total;
}

void Device::empty_pool() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& kv : pool_) {
    clReleaseMemObject(kv.second);
    held_bytes_ -= kv.first;
  }
  pool_.clear();
}

size_t Device::held_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return held_bytes_;
}

size_t Device::peak_held_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return peak_held_bytes_;
}

// ---- profiling ----

void Device::set_profiling(bool on) {
  profiling_ = on;
  next_label_.clear();
}

void Device::label_next_launch(std::string label) {
  if (profiling_) next_label_ = std::move(label);
}

void Device::record_launch(const std::string& name, cl_event event) {
  profile_events_.emplace_back(next_label_.empty() ? name : next_label_, event);
  next_label_.clear();
}

std::vector<ProfileEntry> Device::take_profile() {
  finish();
  std::map<std::string, ProfileEntry> by_name;
  for (auto& [name, event] : profile_events_) {
    cl_ulong t0 = 0, t1 = 0;
    MOMP_CL_CHECK(clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_START, sizeof(t0), &t0, nullptr));
    MOMP_CL_CHECK(clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_END, sizeof(t1), &t1, nullptr));
    clReleaseEvent(event);
    ProfileEntry& e = by_name[name];
    e.what = name;
    ++e.launches;
    e.ms += (double)(t1 - t0) * 1e-6;
  }
  profile_events_.clear();
  std::vector<ProfileEntry> out;
  for (auto& kv : by_name) out.push_back(kv.second);
  std::stable_sort(out.begin(), out.end(),
                   [](const ProfileEntry& a, const ProfileEntry& b) { return a.ms > b.ms; });
  return out;
}

Storage::~Storage() { device_->release(mem_, bytes_); }

namespace {
// Every transfer checks its byte range [offset, offset + bytes) against the buffer first, so a
// bad range is an Error naming the call instead of a driver error or a silent overrun.
// Written as two comparisons so that offset + bytes cannot wrap around.
void check_range(const char* call, const char* which, const Storage& s, size_t offset, size_t bytes) {
  MOMP_CHECK(offset <= s.bytes() && bytes <= s.bytes() - offset,
             call << ": " << which << " range of " << bytes << " bytes at offset " << offset
                  << " is past the end of a device buffer of " << s.bytes() << " bytes");
}
}  // namespace

void Device::write(const Storage& dst, size_t offset_bytes, size_t bytes, const void* src) {
  check_range("Device::write", "destination", dst, offset_bytes, bytes);
  if (bytes == 0) return;
  MOMP_CL_CHECK(
      clEnqueueWriteBuffer(queue_, dst.mem(), CL_TRUE, offset_bytes, bytes, src, 0, nullptr, nullptr));
  ++counters_.copies_to_device;
  ++counters_.host_syncs;
  counters_.bytes_to_device += bytes;
}

void Device::read(const Storage& src, size_t offset_bytes, size_t bytes, void* dst) {
  check_range("Device::read", "source", src, offset_bytes, bytes);
  if (bytes == 0) return;
  MOMP_CL_CHECK(
      clEnqueueReadBuffer(queue_, src.mem(), CL_TRUE, offset_bytes, bytes, dst, 0, nullptr, nullptr));
  ++counters_.copies_to_host;
  ++counters_.host_syncs;
  counters_.bytes_to_host += bytes;
}

void Device::copy(const Storage& src, size_t src_offset, const Storage& dst, size_t dst_offset,
                  size_t bytes) {
  check_range("Device::copy", "source", src, src_offset, bytes);
  check_range("Device::copy", "destination", dst, dst_offset, bytes);
  if (bytes == 0) return;
  MOMP_CL_CHECK(
      clEnqueueCopyBuffer(queue_, src.mem(), dst.mem(), src_offset, dst_offset, bytes, 0, nullptr, nullptr));
}

void Device::fill(const Storage& dst, size_t offset_bytes, size_t bytes, float value) {
  check_range("Device::fill", "destination", dst, offset_bytes, bytes);
  if (bytes == 0) return;
  MOMP_CHECK(offset_bytes % 4 == 0 && bytes % 4 == 0, "fill: unaligned float range");
  const cl_float pattern = value;
  cl_event event = nullptr;
  MOMP_CL_CHECK(clEnqueueFillBuffer(queue_, dst.mem(), &pattern, sizeof(pattern), offset_bytes, bytes, 0,
                                    nullptr, profiling_ ? &event : nullptr));
  ++counters_.launches;  // a fill is device work like a kernel
  if (event) record_launch("fill", event);
}

void Device::finish() {
  MOMP_CL_CHECK(clFinish(queue_));
  ++counters_.host_syncs;
}

cl_event Device::marker() {
  cl_event ev = nullptr;
  MOMP_CL_CHECK(clEnqueueMarkerWithWaitList(queue_, 0, nullptr, &ev));
  return ev;
}

double Device::elapsed_ms(cl_event start, cl_event end) {
  MOMP_CL_CHECK(clWaitForEvents(1, &end));
  cl_ulong t0 = 0, t1 = 0;
  MOMP_CL_CHECK(clGetEventProfilingInfo(start, CL_PROFILING_COMMAND_END, sizeof(t0), &t0, nullptr));
  MOMP_CL_CHECK(clGetEventProfilingInfo(end, CL_PROFILING_COMMAND_END, sizeof(t1), &t1, nullptr));
  clReleaseEvent(start);
  clReleaseEvent(end);
  return (double)(t1 - t0) * 1e-6;
}

}  // namespace momp
