// Pointwise losses of d = pred - target and their derivatives in d. LOSS_SMOOTH_L1 with beta = 0 is L1
// (the quadratic zone is empty), as in PyTorch.
#ifndef VKPOSE_LOSS_FN_GLSL
#define VKPOSE_LOSS_FN_GLSL
#define LOSS_MSE 0
#define LOSS_L1 1
#define LOSS_SMOOTH_L1 2

float loss_value(int kind, float d, float beta) {
  float a = abs(d);
  switch (kind) {
    case LOSS_MSE: return d * d;
    case LOSS_L1: return a;
    default: return a < beta ? 0.5 * d * d / beta : a - 0.5 * beta;
  }
}

float loss_derivative(int kind, float d, float beta) {
  switch (kind) {
    case LOSS_MSE: return 2.0 * d;
    case LOSS_L1: return sign(d);
    default: return abs(d) < beta ? d / beta : sign(d);
  }
}
#endif
