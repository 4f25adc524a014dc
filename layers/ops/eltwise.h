#pragma once
// Elementwise ops: broadcasting arithmetic, scaling and activations.
#include "runtime/tensor.h"

namespace vkp {

enum class Activation { None = 0, ReLU = 1, ELU = 2, GELU = 3, Sigmoid = 4, Tanh = 5 };
const char* activation_name(Activation act);

// Numpy broadcasting over up to 6 dimensions.
Tensor add(Tensor a, Tensor b);
Tensor sub(Tensor a, Tensor b);
Tensor mul(Tensor a, Tensor b);
Tensor div(Tensor a, Tensor b);

Tensor scale(Tensor x, float alpha, float beta = 0.0f);  // alpha * x + beta
Tensor activate(Tensor x, Activation act, float alpha = 1.0f);
inline Tensor relu(Tensor x) { return activate(x, Activation::ReLU); }
inline Tensor elu(Tensor x, float alpha = 1.0f) { return activate(x, Activation::ELU, alpha); }
inline Tensor gelu(Tensor x) { return activate(x, Activation::GELU); }  // exact (erf) form, as PyTorch's default
inline Tensor sigmoid(Tensor x) { return activate(x, Activation::Sigmoid); }
inline Tensor tanh(Tensor x) { return activate(x, Activation::Tanh); }

// grad_x of y = act(x) given grad_y; `x` and `y` are the forward input and output.
Tensor activation_backward(Tensor grad_y, Tensor x, Tensor y, Activation act, float alpha = 1.0f);

// `x` broadcast to `shape` (the inverse of sum_to).
Tensor expand(Tensor x, const Shape& shape);
// The broadcast shape of two shapes, or an Error naming `op` and both shapes.
Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b);

}  // namespace vkp
