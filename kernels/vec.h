// Vector helpers for row kernels: floatV / vloadV / vstoreV of width VW (4, 8 or 16) and
// horizontal sum / max in a fixed tree order (deterministic). A kernel that includes this
// names VW among its tunables (default 8: one AVX2 register on PoCL).
#ifndef MOMP_VEC_H
#define MOMP_VEC_H
#ifndef VW
#define VW 8
#endif
#define MOMP_CAT_(a, b) a##b
#define MOMP_CAT(a, b) MOMP_CAT_(a, b)
#define floatV MOMP_CAT(float, VW)
#define vloadV MOMP_CAT(vload, VW)
#define vstoreV MOMP_CAT(vstore, VW)
#if VW == 4
inline float hsumV(float4 v) { return (v.x + v.y) + (v.z + v.w); }
inline float hmaxV(float4 v) { return fmax(fmax(v.x, v.y), fmax(v.z, v.w)); }
#elif VW == 8
inline float hsumV(float8 v) {
  const float4 a = v.lo + v.hi;
  return (a.x + a.y) + (a.z + a.w);
}
inline float hmaxV(float8 v) {
  const float4 a = fmax(v.lo, v.hi);
  return fmax(fmax(a.x, a.y), fmax(a.z, a.w));
}
#elif VW == 16
inline float hsumV(float16 v) {
  const float8 b = v.lo + v.hi;
  const float4 a = b.lo + b.hi;
  return (a.x + a.y) + (a.z + a.w);
}
inline float hmaxV(float16 v) {
  const float8 b = fmax(v.lo, v.hi);
  const float4 a = fmax(b.lo, b.hi);
  return fmax(fmax(a.x, a.y), fmax(a.z, a.w));
}
#else
#error "VW must be 4, 8 or 16"
#endif
#endif
