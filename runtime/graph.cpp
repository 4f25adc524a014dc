#include "runtime/graph.h"

#include <algorithm>
#include <cstdlib>
#include <numeric>

#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/kernels.h"
#include "runtime/memory.h"
#include "runtime/recorder.h"
#include "runtime/step.h"

namespace vkp {

Shape Tensor::shape() const { return graph_->info(id_).shape; }
int64_t Tensor::numel() const { return vkp::numel(shape()); }
DType Tensor::dtype() const { return graph_->info(id_).dtype; }
std::string Tensor::name() const { return graph_->info(id_).name; }
bool Tensor::requires_grad() const { return graph_->info(id_).requires_grad; }
int64_t Tensor::dim(int axis) const {
  int r = rank();
  int a = axis < 0 ? axis + r : axis;
  if (a < 0 || a >= r) fail("axis {} out of range for tensor '{}' of shape {}", axis, name(), shape_str(shape()));
  return shape()[size_t(a)];
}

std::array<uint32_t, 3> grid_1d(int64_t count, uint32_t local_size) {
  int64_t groups = std::max<int64_t>(1, (count + local_size - 1) / local_size);
  if (groups <= 65535) return {uint32_t(groups), 1, 1};
  int64_t y = (groups + 65534) / 65535;
  int64_t x = (groups + y - 1) / y;
  return {uint32_t(x), uint32_t(y), 1};
}

Graph::Graph(std::shared_ptr<Device> device, Mode mode, std::shared_ptr<ParameterStore> parameters)
    : device_(std::move(device)),
      mode_(mode),
      parameters_(parameters ? std::move(parameters) : std::make_shared<ParameterStore>()) {
  persistent_ = std::make_unique<Arena>(*device_, "graph persistent", 16ull << 20);
  sync_batch_norm = World::get().gradient_sync.sync_batch_norm;  // --sync-bn
}

Graph::~Graph() = default;

Tensor Graph::add_tensor(TensorInfo t) {
  if (t.shape.empty()) t.shape = {1};
  for (int64_t d : t.shape)
    if (d <= 0) fail("tensor '{}' has a non-positive dimension in shape {}", t.name, shape_str(t.shape));
  tensors_.push_back(std::move(t));
  grads_.push_back(-1);
  int id = int(tensors_.size() - 1);
  if (eager()) allocate_eager(id);
  return Tensor(this, id);
}

void Graph::allocate_eager(int id) {
  TensorInfo& t = tensors_[size_t(id)];
  if (t.view_of >= 0 || t.role == TensorRole::Parameter || t.slice.buffer) return;
  t.slice = persistent_->allocate(t.bytes(), t.name);
  if (t.role == TensorRole::Constant) t.slice.buffer->write(t.slice.offset, t.constant_data.data(), t.bytes());
  if (t.host_fill) {
    std::vector<uint8_t> bytes(t.bytes());
    t.host_fill(bytes.data());
    t.slice.buffer->write(t.slice.offset, bytes.data(), bytes.size());
  }
}

Tensor Graph::input(const std::string& name, const Shape& shape, DType dtype) {
  if (compiled_) fail("input '{}': the graph is already compiled", name);
  for (const auto& t : tensors_)
    if (t.role == TensorRole::Input && t.name == name) fail("input '{}' is declared twice", name);
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.dtype = dtype;
  t.role = TensorRole::Input;
  return add_tensor(std::move(t));
}

Tensor Graph::host_input(const std::string& name, const Shape& shape, DType dtype, std::function<void(void*)> fill) {
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.dtype = dtype;
  t.role = TensorRole::Input;
  t.host_fill = std::move(fill);
  return add_tensor(std::move(t));
}

Tensor Graph::constant(const std::string& name, const Shape& shape, std::vector<float> data, bool requires_grad) {
  if (int64_t(data.size()) != numel(shape))
    fail("constant '{}': {} values given for shape {} ({} elements)", name, data.size(), shape_str(shape), numel(shape));
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.role = TensorRole::Constant;
  t.requires_grad = requires_grad;
  t.constant_data = std::move(data);
  return add_tensor(std::move(t));
}

Tensor Graph::constant_int(const std::string& name, const Shape& shape, const std::vector<int32_t>& data) {
  if (int64_t(data.size()) != numel(shape))
    fail("constant '{}': {} values given for shape {}", name, data.size(), shape_str(shape));
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.dtype = DType::I32;
  t.role = TensorRole::Constant;
  t.constant_data.resize(data.size());
  std::memcpy(t.constant_data.data(), data.data(), data.size() * 4);
  return add_tensor(std::move(t));
}

Tensor Graph::parameter(const std::string& name, const Shape& shape, const Init& init) {
  for (size_t i = 0; i < tensors_.size(); ++i)
    if (tensors_[i].role == TensorRole::Parameter && tensors_[i].name == name) {
      if (tensors_[i].shape != shape)
        fail("parameter '{}' is used with shape {} and {}", name, shape_str(tensors_[i].shape), shape_str(shape));
      return Tensor(this, int(i));
    }
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.role = TensorRole::Parameter;
  t.requires_grad = true;
  t.parameter = parameters_->declare(name, shape, init);
  Tensor out = add_tensor(std::move(t));
  if (eager()) {
    // Eager graphs keep each parameter in their own arena (the store's buffers serve compiled steps).
    TensorInfo& ti = info(out);
    ti.slice = persistent_->allocate(ti.bytes(), name);
    std::vector<float> values = parameters_->initial_values(ti.parameter);
    ti.slice.buffer->write(ti.slice.offset, values.data(), ti.bytes());
  }
  return out;
}

Tensor Graph::parameter_rows(Tensor param, int64_t first_row, int64_t rows) {
  const TensorInfo p = info(param);  // a copy: add_tensor grows tensors_
  if (p.role != TensorRole::Parameter || p.view_of >= 0 || p.block_of >= 0)
    fail("parameter_rows: '{}' is not a whole parameter", p.name);
  if (first_row < 0 || rows < 1 || first_row + rows > p.shape[0])
    fail("parameter_rows: rows [{}, {}) are outside parameter '{}' {}", first_row, first_row + rows, p.name,
         shape_str(p.shape));
  const int64_t row = numel(p.shape) / p.shape[0];
  const uint64_t align = storage_alignment(*device_);
  if (uint64_t(first_row * row) * 4 % align)
    fail("parameter_rows: row {} of parameter '{}' starts {} bytes in, not a multiple of the device's storage offset "
         "alignment ({} bytes)",
         first_row, p.name, first_row * row * 4, align);
  TensorInfo t;
  t.name = fmt::format("{}[{}:{}]", p.name, first_row, first_row + rows);
  t.shape = p.shape;
  t.shape[0] = rows;
  t.role = TensorRole::Parameter;
  t.requires_grad = true;
  t.parameter = p.parameter;
  t.block_of = param.id();
  t.block_offset = first_row * row;
  if (eager()) t.slice = {p.slice.buffer, p.slice.offset + uint64_t(t.block_offset) * 4, uint64_t(numel(t.shape)) * 4};
  return add_tensor(std::move(t));
}

Tensor Graph::temporary(const std::string& name, const Shape& shape, DType dtype) {
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.dtype = dtype;
  t.role = TensorRole::Temporary;
  return add_tensor(std::move(t));
}

Tensor Graph::view(Tensor base, const Shape& shape) {
  if (numel(shape) != base.numel())
    fail("reshape of '{}': shape {} has {} elements, {} has {}", base.name(), shape_str(base.shape()), base.numel(),
         shape_str(shape), numel(shape));
  int root = base.id();
  while (info(root).view_of >= 0) root = info(root).view_of;
  TensorInfo t;
  t.name = base.name() + ".view";
  t.shape = shape;
  t.dtype = base.dtype();
  t.role = info(root).role == TensorRole::Temporary ? TensorRole::Temporary : info(root).role;
  t.view_of = root;
  return add_tensor(std::move(t));
}

Tensor Graph::bind(const std::string& name, const Shape& shape, TensorRole role, Slice slice) {
  if (role != TensorRole::Gradient && role != TensorRole::State)
    fail("bind('{}'): only gradient and state tensors are bound to existing bytes", name);
  if (slice.buffer == nullptr || slice.bytes < uint64_t(numel(shape)) * 4)
    fail("bind('{}'): the slice does not hold shape {}", name, shape_str(shape));
  TensorInfo t;
  t.name = name;
  t.shape = shape;
  t.role = role;
  t.slice = slice;
  return add_tensor(std::move(t));
}

Tensor Graph::step_counter() {
  if (step_counter_ < 0)
    step_counter_ = host_input("step_counter", {1}, DType::U32, [this](void* dst) {
                      *static_cast<uint32_t*>(dst) = eager_step_;
                    }).id();
  return Tensor(this, step_counter_);
}

Tensor Graph::find(const std::string& name) {
  for (size_t i = 0; i < tensors_.size(); ++i)
    if (tensors_[i].name == name) return Tensor(this, int(i));
  fail("graph has no tensor named '{}'", name);
}

Slice resolve_slice(const Graph& graph, int id) {
  const TensorInfo& t = graph.info(id);
  if (t.view_of >= 0) {
    Slice s = graph.info(t.view_of).slice;
    s.bytes = t.bytes();
    return s;
  }
  return t.slice;
}

void Graph::check_node(const Node& node) const {
  if (node.push.size() > kMaxPushConstantBytes)
    fail("{}: {} bytes of push constants exceed the {} allowed", node.op, node.push.size(), kMaxPushConstantBytes);
  if (!Kernels::exists(node.kernel)) fail("{}: kernel '{}' is not in the registry", node.op, node.kernel);
  for (const Binding& b : node.bindings)
    if (b.tensor < 0 || size_t(b.tensor) >= tensors_.size()) fail("{}: binding names no tensor", node.op);
}

void Graph::dispatch(Node node) {
  if (compiled_) fail("{}: the graph is already compiled; build a new graph to add ops", node.op);
  check_node(node);
  if (eager()) run_eager(node);
  nodes_.push_back(std::move(node));
}

void Graph::run_eager(const Node& node) {
  Device& dev = *device_;
  std::vector<ResolvedBinding> resolved;
  for (const Binding& b : node.bindings) resolved.push_back(resolve_binding(*this, b));
  VkDescriptorPool pool = VK_NULL_HANDLE;
  if (!dev.use_push_descriptors()) pool = create_descriptor_pool(dev, 1, uint32_t(node.bindings.size()));
  try {
    dev.run_once([&](VkCommandBuffer cmd) {
      full_barrier(cmd);  // order after the previous eager submission
      record_dispatch(dev, cmd, node, resolved, pool);
      host_read_barrier(cmd);
    });
  } catch (const Error& e) {
    if (pool) vkDestroyDescriptorPool(dev.handle(), pool, nullptr);
    fail("{} (op {}, kernel {})", e.what(), node.op, node.kernel);
  }
  if (pool) vkDestroyDescriptorPool(dev.handle(), pool, nullptr);
}

void Graph::retain(Tensor t) { info(t).retained = true; }

std::vector<Tensor> Graph::parameter_tensors() const {
  std::vector<Tensor> out;
  for (size_t i = 0; i < tensors_.size(); ++i)
    if (tensors_[i].role == TensorRole::Parameter && tensors_[i].view_of < 0 && tensors_[i].block_of < 0)
      out.push_back(Tensor(const_cast<Graph*>(this), int(i)));
  return out;
}

bool Graph::has_parameter_grad(Tensor param) const {
  if (grads_.at(size_t(param.id())) >= 0) return true;
  for (size_t i = 0; i < tensors_.size(); ++i)
    if (tensors_[i].block_of == param.id() && grads_[i] >= 0) return true;
  return false;
}

CompiledStep Graph::compile(bool profile) {
  if (eager()) fail("compile(): an eager graph runs its ops as they are added");
  if (compiled_) fail("compile(): this graph is already compiled");
  compiled_ = true;
  return CompiledStep(*this, profile);
}

std::vector<float> Graph::read(Tensor t) {
  if (!eager()) fail("read('{}'): use the CompiledStep to read a captured graph's tensors", t.name());
  std::vector<float> out(size_t(t.numel()));
  Slice s = resolve_slice(*this, t.id());
  s.buffer->read(s.offset, out.data(), s.bytes);
  return out;
}

std::vector<int32_t> Graph::read_int(Tensor t) {
  std::vector<float> raw = read(t);
  std::vector<int32_t> out(raw.size());
  std::memcpy(out.data(), raw.data(), raw.size() * 4);
  return out;
}

void Graph::write(Tensor t, const std::vector<float>& data) {
  if (!eager()) fail("write('{}'): use CompiledStep::upload for a captured graph", t.name());
  if (int64_t(data.size()) != t.numel())
    fail("write('{}'): {} values for shape {}", t.name(), data.size(), shape_str(t.shape()));
  Slice s = resolve_slice(*this, t.id());
  s.buffer->write(s.offset, data.data(), s.bytes);
}

void read_as_texels(const Graph& g, Node& node, const std::vector<TexelOperand>& operands) {
  static const bool off = [] {
    const char* v = std::getenv("VKPOSE_TEXEL_OPERANDS");
    return v && std::string(v) == "0";
  }();
  const DeviceProfile& p = g.device().profile();
  if (off || p.kernel_profile == KernelProfile::Gpu || !p.texel_operands || !Kernels::exists(node.kernel + "_texels"))
    return;
  for (const TexelOperand& o : operands) {
    const uint64_t texel = 4ull * o.floats;
    const uint64_t bytes = g.info(node.bindings[size_t(o.binding)].tensor).bytes();
    if (bytes % texel || bytes / texel > p.max_texel_buffer_elements) return;
  }
  node.kernel += "_texels";
  for (const TexelOperand& o : operands) node.bindings[size_t(o.binding)].texel_floats = o.floats;
}

bool elementwise_blocks(const Graph& g, int64_t count) {
  const DeviceProfile& p = g.device().profile();
  return p.kernel_profile == KernelProfile::Cpu && p.int64 && count >= 8 && count % 8 == 0;
}

uint32_t elementwise_invocations(const Graph& g, int64_t count) {
  return uint32_t(elementwise_blocks(g, count) ? count / 8 : count);
}

}  // namespace vkp
