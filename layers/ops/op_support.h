#pragma once
// Helpers every op family uses: shape checks that name the op, and node construction.
#include <cstdlib>
#include <initializer_list>
#include <string>

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/kernels.h"

namespace vkp::ops {

inline Graph& graph_of(const char* op, std::initializer_list<Tensor> tensors) {
  Graph* g = nullptr;
  for (const Tensor& t : tensors) {
    if (!t.valid()) continue;
    if (g && &t.graph() != g) fail("{}: operands belong to different graphs", op);
    g = &t.graph();
  }
  if (!g) fail("{}: no valid operand", op);
  return *g;
}

inline void require_f32(const char* op, const Tensor& t) {
  if (t.dtype() != DType::F32) fail("{}: tensor '{}' must be f32, is {}", op, t.name(), dtype_name(t.dtype()));
}

inline bool gpu_profile(const Graph& g) { return g.device().profile().kernel_profile == KernelProfile::Gpu; }

// Normalizes a possibly negative axis, naming the op and tensor when it is out of range.
inline int normalize_axis(const char* op, const Tensor& t, int axis) {
  int r = t.rank();
  int a = axis < 0 ? axis + r : axis;
  if (a < 0 || a >= r) fail("{}: axis {} is out of range for '{}' of shape {}", op, axis, t.name(), shape_str(t.shape()));
  return a;
}

// Invocations per row for the GPU-profile row kernels (softmax, layer norm): up to 256, but no more than a
// power of two covering the row, so that short rows do not leave most of a workgroup idle.
inline uint32_t row_workgroup_size(int64_t cols) {
  uint32_t n = 32;
  while (n < 256 && int64_t(n) < cols) n *= 2;
  return n;
}

inline Node make_node(const std::string& op, const std::string& kernel, std::vector<Binding> bindings,
                      std::array<uint32_t, 3> groups, std::vector<uint32_t> spec = {}) {
  Node n;
  n.op = op;
  n.kernel = kernel;
  n.bindings = std::move(bindings);
  n.groups = groups;
  n.spec = std::move(spec);
  return n;
}

inline Binding in(const Tensor& t) { return {t.id(), Access::Read}; }
inline Binding out(const Tensor& t) { return {t.id(), Access::Write}; }
inline Binding inout(const Tensor& t) { return {t.id(), Access::ReadWrite}; }

// read_as_texels (runtime/graph.h) with `floats` floats per texel (1: R32F, 4: RGBA32F) for every listed binding.
inline void read_as_texels(const Graph& g, Node& node, std::initializer_list<int> bindings, uint8_t floats = 1) {
  std::vector<TexelOperand> operands;
  for (int i : bindings) operands.push_back({i, floats});
  ::vkp::read_as_texels(g, node, operands);
}

}  // namespace vkp::ops
