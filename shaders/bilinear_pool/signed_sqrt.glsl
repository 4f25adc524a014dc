// The signed square root of bilinear pooling and its derivative: f(u) = sign(u) sqrt(|u| + eps) (identity without
// SIGNED_SQRT), f'(u) = 1 / (2 sqrt(|u| + eps)).
#ifndef VKPOSE_SIGNED_SQRT_GLSL
#define VKPOSE_SIGNED_SQRT_GLSL
float pooled_value(bool signed_sqrt, float u, float eps) { return signed_sqrt ? sign(u) * sqrt(abs(u) + eps) : u; }
float pooled_derivative(bool signed_sqrt, float u, float eps) { return signed_sqrt ? 0.5 * inversesqrt(abs(u) + eps) : 1.0; }
// 1 / max(|y|, 1e-12) from |y|^2 (F.normalize's clamp).
float inverse_norm(float sum_sq) { return 1.0 / max(sqrt(sum_sq), 1e-12); }
#endif
