// Device tensors: (storage, element offset, shape, dtype), row-major and contiguous.
// Views (reshape, leading-dimension slices) share storage. Host copies are explicit calls
// (from_host / to_host / copy_from_host) so every round trip is visible in review.
#pragma once
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "core/device.hpp"

namespace momp {

enum class DType { f32, i32 };
inline size_t dtype_bytes(DType) { return 4; }
const char* dtype_name(DType d);

using Shape = std::vector<size_t>;
size_t shape_numel(const Shape& s);
std::string shape_str(const Shape& s);

class Tensor {
 public:
  Tensor() = default;
  /// Uninitialised device tensor from the device's pool.
  static Tensor empty(Device& device, const Shape& shape, DType dtype = DType::f32);
  static Tensor zeros(Device& device, const Shape& shape, DType dtype = DType::f32);
  /// Copies host values to a new device tensor (blocking).
  static Tensor from_host(Device& device, const Shape& shape, const std::vector<float>& values);
  static Tensor from_host_i32(Device& device, const Shape& shape, const std::vector<int32_t>& values);

  std::vector<float> to_host() const;        ///< blocking read (a host sync)
  std::vector<int32_t> to_host_i32() const;  ///< blocking read (a host sync)
  void copy_from_host(const std::vector<float>& values) const;
  void copy_from_host_i32(const std::vector<int32_t>& values) const;
  /// Device-to-device copy of all elements (shapes must hold the same count).
  void copy_from(const Tensor& src) const;
  void fill_zero() const { fill(0.0f); }
  /// Every element = value (f32; for i32 only 0 is meaningful). No host wait.
  void fill(float value) const;

  /// Same storage, new shape with the same element count.
  Tensor view(const Shape& shape) const;
  /// Rows [begin, end) of the first dimension, sharing storage.
  Tensor slice(size_t begin, size_t end) const;

  bool defined() const { return storage_ != nullptr; }
  const Shape& shape() const { return shape_; }
  size_t dim(size_t i) const;
  size_t rank() const { return shape_.size(); }
  size_t numel() const { return shape_numel(shape_); }
  DType dtype() const { return dtype_; }
  size_t offset() const { return offset_; }  ///< in elements
  cl_mem buffer() const { return storage_->mem(); }
  Device& device() const { return storage_->device(); }
  const std::shared_ptr<Storage>& storage() const { return storage_; }

  /// A tensor over existing storage (parameter views into a flat buffer, guard-zone tests).
  Tensor(std::shared_ptr<Storage> storage, size_t offset, Shape shape, DType dtype);

 private:
  std::shared_ptr<Storage> storage_;
  size_t offset_ = 0;
  Shape shape_;
  DType dtype_ = DType::f32;
};

/// Kernel argument convention: a tensor is passed as (buffer, ulong element offset).
void set_kernel_arg(cl_kernel k, cl_uint& index, const Tensor& t);

/// Throws ShapeError "<op>: <what> has shape [..], expected [..]" when shapes differ.
void check_shape(const char* op, const char* what, const Tensor& t, const Shape& expected);

}  // namespace momp
