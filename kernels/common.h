// Shared definitions for every kernel (inlined by cmake/embed_kernels.cmake).
// Convention: each tensor argument is a (global pointer, ulong element offset) pair, so views
// into pooled or flat parameter buffers need no sub-buffers.
#define TENSOR(type, name) __global type* restrict name##_base, const ulong name##_off
#define CTENSOR(type, name) __global const type* restrict name##_base, const ulong name##_off
#define AT(name) (name##_base + name##_off)
