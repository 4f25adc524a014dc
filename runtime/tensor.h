#pragma once
// Symbolic tensors: a handle (graph, id) whose shape and dtype are known when the graph is built.
#include <cstdint>
#include <string>
#include <vector>

namespace vkp {

using Shape = std::vector<int64_t>;

enum class DType : uint8_t { F32, I32, U32 };
inline uint32_t dtype_size(DType) { return 4; }
const char* dtype_name(DType dtype);

int64_t numel(const Shape& shape);
std::string shape_str(const Shape& shape);

// Where a tensor lives. Everything but Temporary is persistent for the graph's lifetime; temporaries get an
// offset in the planned step arena (or their own slice in eager mode).
enum class TensorRole { Input, Constant, Parameter, Gradient, State, Temporary };

class Graph;

class Tensor {
 public:
  Tensor() = default;
  Tensor(Graph* graph, int id) : graph_(graph), id_(id) {}

  bool valid() const { return graph_ != nullptr; }
  explicit operator bool() const { return valid(); }
  Graph& graph() const { return *graph_; }
  int id() const { return id_; }

  // By value: the graph's tensor table grows while ops run, so references into it would dangle.
  Shape shape() const;
  int rank() const { return int(shape().size()); }
  int64_t dim(int axis) const;  // negative axes count from the end
  int64_t numel() const;
  DType dtype() const;
  std::string name() const;
  bool requires_grad() const;
  bool operator==(const Tensor& other) const { return graph_ == other.graph_ && id_ == other.id_; }

 private:
  Graph* graph_ = nullptr;
  int id_ = -1;
};

}  // namespace vkp
