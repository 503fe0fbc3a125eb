// Pointwise activations and their backward passes. Each work-item handles VW consecutive
// elements as one vector (PoCL then calls its vector erf / exp, about 10x faster than the
// scalar calls it makes for one element per work-item); the last, partial vector is done one
// element at a time (bounds-checked tail).
// ACT selects the function at build time (a run-time switch also costs vectorisation):
//   0 GELU, exact erf form 0.5 x (1 + erf(x / sqrt 2));
//   1 GELU, tanh approximation 0.5 x (1 + tanh(u)), u = sqrt(2/pi) (x + 0.044715 x^3),
//     evaluated as x * sigmoid(2u), the same function without the cancellation of 1 + tanh(u)
//     for large negative x;
//   2 Softsign x / (1 + |x|).
// Tunables: VW (vector width 4/8/16, default 8, vec.h); ACT is a variant, not a tunable.
// The host launches fixed 1-D groups of 256 work-items.
#include "common.h"
#include "vec.h"

#define GELU_ERF 0
#define GELU_TANH 1
#define SOFTSIGN 2
#ifndef ACT
#define ACT GELU_ERF
#endif

#define INV_SQRT_2PI_F 0.39894228040143268f
#define SQRT_2_OVER_PI_F 0.79788456080286536f
#define GELU_TANH_K 0.044715f

// s = 1 / (1 + exp(-2u)) and 1 - s, both without cancellation.
inline void sigmoid_pair(const floatV u, floatV* s, floatV* one_minus_s) {
  const floatV e = exp(-2.0f * fabs(u)), a = 1.0f / (1.0f + e), b = e * a;
  *s = u >= 0.0f ? a : b;
  *one_minus_s = u >= 0.0f ? b : a;
}

inline floatV act_forward(const floatV x) {
#if ACT == GELU_ERF
  return 0.5f * x * (1.0f + erf(x * M_SQRT1_2_F));
#elif ACT == GELU_TANH
  floatV s, t;
  sigmoid_pair(SQRT_2_OVER_PI_F * (x + GELU_TANH_K * x * x * x), &s, &t);
  return x * s;
#else
  return x / (1.0f + fabs(x));
#endif
}

// d act / dx at x.
inline floatV act_derivative(const floatV x) {
#if ACT == GELU_ERF
  return 0.5f * (1.0f + erf(x * M_SQRT1_2_F)) + x * INV_SQRT_2PI_F * exp(-0.5f * x * x);
#elif ACT == GELU_TANH
  floatV s, t;
  sigmoid_pair(SQRT_2_OVER_PI_F * (x + GELU_TANH_K * x * x * x), &s, &t);
  return s + 2.0f * x * s * t * SQRT_2_OVER_PI_F * (1.0f + 3.0f * GELU_TANH_K * x * x);
#else
  const floatV d = 1.0f + fabs(x);
  return 1.0f / (d * d);
#endif
}

// y = act(x) over n elements; work-item i covers [i * VW, i * VW + VW).
__kernel void activation_forward(const uint n, CTENSOR(float, x), TENSOR(float, y)) {
  const uint i = get_global_id(0) * VW;
  if (i + VW <= n) {
    vstoreV(act_forward(vloadV(0, AT(x) + i)), 0, AT(y) + i);
  } else {
    for (uint k = i; k < n; ++k) AT(y)[k] = act_forward((floatV)(AT(x)[k])).s0;
  }
}

// dx = beta * dx + act'(x) * dy (beta == 0 never reads dx).
__kernel void activation_backward(const uint n, CTENSOR(float, x), CTENSOR(float, dy),
                                  const float beta, TENSOR(float, dx)) {
  const uint i = get_global_id(0) * VW;
  if (i + VW <= n) {
    const floatV g = act_derivative(vloadV(0, AT(x) + i)) * vloadV(0, AT(dy) + i);
    vstoreV(beta == 0.0f ? g : beta * vloadV(0, AT(dx) + i) + g, 0, AT(dx) + i);
  } else {
    for (uint k = i; k < n; ++k) {
      const float g = act_derivative((floatV)(AT(x)[k])).s0 * AT(dy)[k];
      AT(dx)[k] = beta == 0.0f ? g : beta * AT(dx)[k] + g;
    }
  }
}
