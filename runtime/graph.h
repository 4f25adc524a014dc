#pragma once
// The Graph: ops append kernel nodes over symbolic tensors; backward() appends the gradient nodes;
// compile() plans memory and records the whole step into one command buffer that is replayed.
// In eager mode every node runs as soon as it is appended (tests, debugging), through the same kernels.
#include <array>
#include <cstring>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "runtime/memory.h"
#include "runtime/parameters.h"
#include "runtime/tensor.h"

namespace vkp {

class Device;
class CompiledStep;

enum class Access : uint8_t { Read, Write, ReadWrite };

struct Binding {
  int tensor = -1;
  Access access = Access::Read;
  // Floats per texel where the kernel reads the tensor through a uniform texel buffer (a GLSL samplerBuffer):
  // 1 (R32F) or 4 (RGBA32F, the tensor's bytes a multiple of 16); 0 for a storage buffer. On lavapipe a texel
  // fetch inside a loop costs a fraction of a storage-buffer load (docs/throughput.md). Reads only.
  uint8_t texel_floats = 0;
};

// One kernel dispatch.
struct Node {
  std::string op;      // the op that emitted it, for errors and the profile table ("matmul", "adam")
  std::string kernel;  // registry name, "<family>/<file>"
  std::vector<uint32_t> spec;  // specialization constants 0..n-1
  std::vector<uint8_t> push;   // push constants, at most 128 bytes
  std::vector<Binding> bindings;
  std::array<uint32_t, 3> groups{1, 1, 1};

  template <typename T>
  void set_push(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    push.resize(sizeof(T));
    std::memcpy(push.data(), &value, sizeof(T));
  }
};

// Workgroup counts for `count` invocations of `local_size` threads; beyond 65535 groups the grid folds into y
// (shaders use linear_invocation() from common/index.glsl).
std::array<uint32_t, 3> grid_1d(int64_t count, uint32_t local_size);

// The gradient of each input (an invalid Tensor where there is none), given the gradient of each output.
using GradList = std::vector<Tensor>;
using BackwardFn = std::function<GradList(const GradList& grad_outputs)>;

struct TensorInfo {
  std::string name;
  Shape shape;
  DType dtype = DType::F32;
  TensorRole role = TensorRole::Temporary;
  bool requires_grad = false;
  int view_of = -1;          // a reshape view shares its base's bytes
  int parameter = -1;        // index in the ParameterStore for Parameter and Gradient roles
  // A row block of a parameter (Graph::parameter_rows): the block tensor of parameter `block_of` whose elements
  // start `block_offset` elements into the parameter's (values, gradient); -1 for whole tensors.
  int block_of = -1;
  int64_t block_offset = 0;
  bool retained = false;     // readable after a compiled step runs
  std::vector<float> constant_data;     // Constant role: uploaded at compile (bit patterns for ints)
  std::function<void(void*)> host_fill; // Input role, optional: refilled by the host before every run
  Slice slice;               // assigned storage
  uint64_t bytes() const { return uint64_t(numel(shape)) * dtype_size(dtype); }
};

struct TapeEntry {
  std::string op;
  std::vector<int> inputs;
  std::vector<int> outputs;
  BackwardFn backward;
};

class Graph {
 public:
  enum class Mode { Capture, Eager };

  explicit Graph(std::shared_ptr<Device> device, Mode mode = Mode::Capture,
                 std::shared_ptr<ParameterStore> parameters = nullptr);
  ~Graph();
  Graph(const Graph&) = delete;
  Graph& operator=(const Graph&) = delete;

  Device& device() const { return *device_; }
  const std::shared_ptr<Device>& device_ptr() const { return device_; }
  Mode mode() const { return mode_; }
  bool eager() const { return mode_ == Mode::Eager; }
  ParameterStore& parameters() const { return *parameters_; }
  const std::shared_ptr<ParameterStore>& parameters_ptr() const { return parameters_; }

  // Training mode switches dropout on; evaluation graphs set it false.
  bool training = true;
  // Seed for the graph's random ops (dropout); the step index is mixed in at every replay.
  uint64_t seed = 0;
  // In a data-parallel job (runtime/distributed.h) a compiled step averages the parameter gradients across the ranks
  // between the backward pass and the optimizer; false keeps this graph's gradients to this rank.
  bool sync_gradients = true;
  // In a data-parallel job, BatchNorm in Train mode uses the statistics of the whole global batch, averaged across
  // the ranks inside the step (SyncBatchNorm), instead of each rank's own; nothing changes on one rank. Set from
  // World::get().gradient_sync.sync_batch_norm (--sync-bn) when the graph is made.
  bool sync_batch_norm = false;

  // --- tensors ---
  Tensor input(const std::string& name, const Shape& shape, DType dtype = DType::F32);
  // An input the host refills before every run (learning rates, step counters): `fill` writes bytes().
  Tensor host_input(const std::string& name, const Shape& shape, DType dtype, std::function<void(void*)> fill);
  Tensor constant(const std::string& name, const Shape& shape, std::vector<float> data, bool requires_grad = false);
  Tensor constant_int(const std::string& name, const Shape& shape, const std::vector<int32_t>& data);
  Tensor parameter(const std::string& name, const Shape& shape, const Init& init);
  // Rows [first_row, first_row + rows) of a parameter as a parameter tensor of its own binding, over the same
  // values and gradient bytes: for a parameter larger than one storage binding (maxStorageBufferRange; lavapipe
  // binds 128 MiB, VGG19's fc6 weight is 392 MiB), which the ops then see only block by block. Checkpoints and
  // the optimizer see the whole parameter, so the blocks a graph uses must together cover it.
  Tensor parameter_rows(Tensor param, int64_t first_row, int64_t rows);
  Tensor temporary(const std::string& name, const Shape& shape, DType dtype = DType::F32);
  Tensor view(Tensor base, const Shape& shape);  // same bytes, new shape (reshape)
  // A tensor over bytes that already exist (parameter gradients, optimizer state): the planner leaves it
  // alone and the hazard tracker sees its real byte range. `role` must be Gradient or State.
  Tensor bind(const std::string& name, const Shape& shape, TensorRole role, Slice slice);
  // The per-run step counter (u32), incremented by the host at every replay; random ops hash it in.
  Tensor step_counter();

  TensorInfo& info(int id) { return tensors_.at(size_t(id)); }
  const TensorInfo& info(int id) const { return tensors_.at(size_t(id)); }
  TensorInfo& info(Tensor t) { return info(t.id()); }
  size_t tensor_count() const { return tensors_.size(); }
  Tensor tensor(int id) { return Tensor(this, id); }
  Tensor find(const std::string& name);

  // --- nodes and autograd ---
  void dispatch(Node node);  // eager mode: runs it now
  // Records that `outputs` were computed from `inputs` by `op`, with the rule for its gradient.
  // Outputs require a gradient when any input does; nothing is recorded otherwise.
  void record(const std::string& op, const std::vector<Tensor>& inputs, const std::vector<Tensor>& outputs,
              BackwardFn backward);
  // Appends the gradient nodes of scalar `loss` with respect to every tensor that requires a gradient.
  // Parameter gradients land in the ParameterStore's gradient buffer.
  void backward(Tensor loss);
  // The same from any output, seeded with `grad_output` (its shape): d sum(output * grad_output).
  void backward_from(Tensor output, Tensor grad_output);
  // Called by an optimizer before it appends its nodes: the nodes so far compute the gradients, those after use
  // them, and that is where a compiled step all-reduces them. The first call counts.
  void mark_gradients_complete();
  // In a data-parallel job: before the next node runs, replace each of `tensors` by its mean over the ranks (on the
  // host, in place; the ranks hold equal shares of the batch). A compiled step splits its command buffer there;
  // eager graphs average at once; in a world of one nothing happens. SyncBatchNorm's statistics use it.
  void average_across_ranks(const std::vector<Tensor>& tensors);
  struct RankAverage {
    size_t before_node = 0;
    std::vector<int> tensors;
  };
  const std::vector<RankAverage>& rank_averages() const { return rank_averages_; }
  int64_t gradients_complete_at() const { return gradients_complete_at_; }  // a node index; -1 when never marked
  Tensor grad(Tensor t) const;  // invalid when t got no gradient
  void retain(Tensor t);        // keep readable after a compiled run

  const std::vector<Node>& nodes() const { return nodes_; }
  const std::vector<TapeEntry>& tape() const { return tape_; }
  // Parameter tensors used by this graph, in declaration order (whole parameters: not their row blocks).
  std::vector<Tensor> parameter_tensors() const;
  // Whether the graph computes a gradient for `param` (itself or, for a parameter used by row blocks, its blocks).
  bool has_parameter_grad(Tensor param) const;

  // --- execution ---
  CompiledStep compile(bool profile = false);
  // Eager mode: read any tensor; after compile(): only persistent or retained tensors (see CompiledStep::read).
  std::vector<float> read(Tensor t);
  std::vector<int32_t> read_int(Tensor t);
  void write(Tensor t, const std::vector<float>& data);  // eager inputs

 private:
  friend class CompiledStep;
  Tensor add_tensor(TensorInfo info);
  void allocate_eager(int id);
  void run_eager(const Node& node);
  void check_node(const Node& node) const;
  void accumulate_grad(int id, Tensor g);
  Tensor materialize_parameter_grad(Tensor param, Tensor g);

  std::shared_ptr<Device> device_;
  Mode mode_;
  std::shared_ptr<ParameterStore> parameters_;
  std::vector<TensorInfo> tensors_;
  std::vector<Node> nodes_;
  std::vector<TapeEntry> tape_;
  std::vector<int> grads_;  // tensor id -> gradient tensor id or -1
  std::unique_ptr<Arena> persistent_;  // inputs, constants, and in eager mode everything
  int step_counter_ = -1;
  int64_t gradients_complete_at_ = -1;
  std::vector<RankAverage> rank_averages_;
  uint32_t eager_step_ = 0;
  bool compiled_ = false;
};

// The bytes of a tensor (resolving views to their base).
Slice resolve_slice(const Graph& graph, int id);

// One input a kernel's texel variant reads as a texel buffer: its binding and floats per texel (1: R32F, 4: RGBA32F).
struct TexelOperand {
  int binding;
  uint8_t floats;
};

// Switches `node` to its kernel's texel variant ("<kernel>_texels": the same source compiled with OPERAND_TEXELS=1,
// which declares the listed bindings as samplerBuffers) where that variant exists, the device runs the CPU profile
// (the variants are measured on lavapipe only), has texel buffers and every listed tensor fits one; otherwise leaves
// it as it is. On lavapipe a texel fetch costs a fraction of a storage-buffer load (docs/throughput.md).
// VKPOSE_TEXEL_OPERANDS=0 keeps the storage-buffer variants everywhere, to compare the two in one build.
void read_as_texels(const Graph& g, Node& node, const std::vector<TexelOperand>& operands);

// Whether a CPU-profile elementwise kernel over `count` elements takes 8 per invocation (BLOCK8,
// shaders/common/block8.glsl): lavapipe stores them as one 64-bit-component block, without a branch.
bool elementwise_blocks(const Graph& g, int64_t count);
// The invocations such a kernel dispatches: count / 8 with blocks, else count.
uint32_t elementwise_invocations(const Graph& g, int64_t count);

}  // namespace vkp
