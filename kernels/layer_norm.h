// One row's layer-norm statistics: mean and rstd = 1 / sqrt(var + eps) with the biased
// variance, two passes in floatV (vec.h, which the including file includes first) then the
// scalar tail, each summed in hsumV's fixed tree. layer_norm_forward (kernels/layer_norm.cl)
// and gemm_nt_rows's fused prologue (kernels/gemm.cl) both use it, at the same VW (8), so a
// layer norm fused into a GEMM normalises to the bits of the separate kernel.
#ifndef MOMP_LAYER_NORM_H
#define MOMP_LAYER_NORM_H
inline float2 layer_norm_stats(__global const float* xr, const uint cols, const float eps) {
  const uint nv = cols / VW * VW;
  floatV sv = (floatV)(0.0f);
  float st = 0.0f;
  for (uint c = 0; c < nv; c += VW) sv += vloadV(0, xr + c);
  for (uint c = nv; c < cols; ++c) st += xr[c];
  const float m = (hsumV(sv) + st) / (float)cols;
  sv = (floatV)(0.0f);
  st = 0.0f;
  for (uint c = 0; c < nv; c += VW) {
    const floatV d = vloadV(0, xr + c) - m;
    sv += d * d;
  }
  for (uint c = nv; c < cols; ++c) st += (xr[c] - m) * (xr[c] - m);
  return (float2)(m, 1.0f / sqrt((hsumV(sv) + st) / (float)cols + eps));
}
#endif
