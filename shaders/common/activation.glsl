// Activation functions and their derivatives, shared by the elementwise kernels and GEMM epilogues.
#ifndef VKPOSE_ACTIVATION_GLSL
#define VKPOSE_ACTIVATION_GLSL
#define ACT_NONE 0
#define ACT_RELU 1
#define ACT_ELU 2
#define ACT_GELU 3
#define ACT_SIGMOID 4
#define ACT_TANH 5

// erf by Abramowitz & Stegun 7.1.26 refined: |error| < 1.5e-7, enough for float32 GELU (PyTorch's exact form).
float erf_approx(float x) {
  float s = sign(x);
  float a = abs(x);
  float t = 1.0 / (1.0 + 0.3275911 * a);
  float y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t * exp(-a * a);
  return s * y;
}

float activate(int act, float x, float alpha) {
  switch (act) {
    case ACT_RELU: return max(x, 0.0);
    case ACT_ELU: return x > 0.0 ? x : alpha * (exp(x) - 1.0);
    case ACT_GELU: return 0.5 * x * (1.0 + erf_approx(x * 0.70710678118654752));
    case ACT_SIGMOID: return 1.0 / (1.0 + exp(-x));
    case ACT_TANH: return tanh(x);
    default: return x;
  }
}

// d activation / dx, from the input x and the output y (whichever is cheaper per function).
float activate_derivative(int act, float x, float y, float alpha) {
  switch (act) {
    case ACT_RELU: return x > 0.0 ? 1.0 : 0.0;
    case ACT_ELU: return x > 0.0 ? 1.0 : y + alpha;
    case ACT_GELU: {
      float cdf = 0.5 * (1.0 + erf_approx(x * 0.70710678118654752));
      float pdf = 0.39894228040143268 * exp(-0.5 * x * x);
      return cdf + x * pdf;
    }
    case ACT_SIGMOID: return y * (1.0 - y);
    case ACT_TANH: return 1.0 - y * y;
    default: return 1.0;
  }
}
#endif
