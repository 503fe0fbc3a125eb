// One row's layer-norm statistics: mean and rstd = 1 / sqrt(var + eps) with the biased
// variance, two passes in floatV (vec.h, which the including file includes first) then the
// scalar tail, each summed in hsumV's fixed tree. layer_norm_forward (kernels/layer_norm.cl)
// and the GEMMs' fused prologue (kernels/gemm.cl, layer_norm_rows_local) both use it, at the
// same VW (8), so a layer norm fused into a GEMM normalises to the bits of the separate kernel.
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

// Rows [0, rows) of x (row stride ldx) layer-normalised into out (row stride cols) with gain g
// and bias b: layer_norm_forward's statistics and its formula, h = (x - mean) * rstd, then
// h * g + b, so every element has the bits that kernel writes.
inline void layer_norm_rows_local(__global const float* x, const ulong ldx, const uint rows, const uint cols,
                                  __global const float* g, __global const float* b, const float eps,
                                  __local float* out) {
  const uint nv = cols / VW * VW;
  for (uint r = 0; r < rows; ++r) {
    __global const float* xr = x + (ulong)r * ldx;
    __local float* yr = out + r * cols;
    const float2 stats = layer_norm_stats(xr, cols, eps);
    const float m = stats.x, rs = stats.y;
    for (uint c = 0; c < nv; c += VW) {
      const floatV h = (vloadV(0, xr + c) - m) * rs;
      vstoreV(h * vloadV(0, g + c) + vloadV(0, b + c), 0, yr + c);
    }
    for (uint c = nv; c < cols; ++c) {
      const float h = (xr[c] - m) * rs;
      yr[c] = h * g[c] + b[c];
    }
  }
}
#endif
