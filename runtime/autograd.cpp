// Reverse-mode differentiation over the tape of recorded ops.
#include <algorithm>

#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"

namespace vkp {

namespace {

struct CountPush {
  uint32_t count;
};

}  // namespace

void Graph::record(const std::string& op, const std::vector<Tensor>& inputs, const std::vector<Tensor>& outputs,
                   BackwardFn backward) {
  bool needs = std::any_of(inputs.begin(), inputs.end(), [](const Tensor& t) { return t.valid() && t.requires_grad(); });
  if (!needs) return;
  TapeEntry e;
  e.op = op;
  for (const Tensor& t : inputs) e.inputs.push_back(t.valid() ? t.id() : -1);
  for (const Tensor& t : outputs) {
    info(t).requires_grad = true;
    e.outputs.push_back(t.id());
  }
  e.backward = std::move(backward);
  tape_.push_back(std::move(e));
}

Tensor Graph::grad(Tensor t) const {
  int g = grads_.at(size_t(t.id()));
  return g < 0 ? Tensor() : Tensor(const_cast<Graph*>(this), g);
}

void Graph::mark_gradients_complete() {
  if (gradients_complete_at_ < 0) gradients_complete_at_ = int64_t(nodes_.size());
}

void Graph::average_across_ranks(const std::vector<Tensor>& tensors) {
  World& world = World::get();
  std::vector<int> ids;
  for (const Tensor& t : tensors) {
    if (!t.valid() || &t.graph() != this) fail("average_across_ranks: a tensor is not of this graph");
    if (info(t).dtype != DType::F32) fail("average_across_ranks: '{}' is not float32", info(t).name);
    ids.push_back(t.id());
  }
  if (!eager()) {
    rank_averages_.push_back({nodes_.size(), std::move(ids)});
    return;
  }
  if (!world.distributed()) return;
  for (int id : ids) {
    const Slice s = resolve_slice(*this, id);
    std::vector<float> v(s.bytes / 4);
    s.buffer->read(s.offset, v.data(), s.bytes);
    world.sum(v.data(), v.size(), "averaging '" + info(id).name + "' across the ranks");
    for (float& x : v) x /= float(world.size());
    s.buffer->write(s.offset, v.data(), s.bytes);
  }
}

void Graph::accumulate_grad(int id, Tensor g) {
  // By value: temporary() grows grads_, which would leave a reference into it dangling.
  int slot = grads_[size_t(id)];
  if (slot < 0) {
    grads_[size_t(id)] = g.id();
    return;
  }
  Tensor sum = temporary("grad." + info(id).name, info(id).shape);
  Node n;
  n.op = "grad_accumulate";
  n.kernel = "runtime/accumulate";
  n.set_push(CountPush{uint32_t(sum.numel())});
  n.bindings = {{slot, Access::Read}, {g.id(), Access::Read}, {sum.id(), Access::Write}};
  n.spec = {uint32_t(elementwise_blocks(*this, sum.numel()))};
  n.groups = grid_1d(elementwise_invocations(*this, sum.numel()), 256);
  read_as_texels(*this, n, {{0, 1}, {1, 1}});
  dispatch(std::move(n));
  grads_[size_t(id)] = sum.id();
}

Tensor Graph::materialize_parameter_grad(Tensor param, Tensor g) {
  const TensorInfo& p = info(param);
  Slice slot;
  if (!eager()) {
    const auto& entry = parameters_->entry(p.parameter);
    slot = {&parameters_->grads(), (entry.offset + uint64_t(p.block_offset)) * 4, p.bytes()};
  }
  // The node that produced the gradient (or the base of the view it is) writes straight into the
  // parameter's gradient slot: no copy. A tensor already bound to another parameter's slot is copied.
  int base = info(g).view_of >= 0 ? info(g).view_of : g.id();
  TensorInfo& bi = info(base);
  if (!eager() && bi.role == TensorRole::Temporary && bi.bytes() == info(g).bytes()) {
    bi.role = TensorRole::Gradient;
    bi.parameter = p.parameter;
    bi.slice = slot;
    if (base != g.id()) info(g).role = TensorRole::Gradient;
    return g;
  }
  std::string name = "grad." + p.name;
  Shape shape = p.shape;
  int parameter = p.parameter;
  Tensor out = eager() ? temporary(name, shape) : bind(name, shape, TensorRole::Gradient, slot);
  info(out).role = TensorRole::Gradient;
  info(out).parameter = parameter;
  Node n;
  n.op = "grad_to_parameter";
  n.kernel = "runtime/copy";
  n.set_push(CountPush{uint32_t(out.numel())});
  n.bindings = {{g.id(), Access::Read}, {out.id(), Access::Write}};
  n.groups = grid_1d(out.numel(), 256);
  dispatch(std::move(n));
  return out;
}

void Graph::backward(Tensor loss) {
  if (loss.numel() != 1) fail("backward: loss '{}' must be a scalar, has shape {}", loss.name(), shape_str(loss.shape()));
  // d loss / d loss = 1: a constant, uploaded once, so the replayed step spends no dispatch on it.
  backward_from(loss, constant("grad." + loss.name(), loss.shape(), {1.0f}));
}

void Graph::backward_from(Tensor output, Tensor grad_output) {
  if (!output.requires_grad())
    fail("backward: '{}' does not depend on any parameter or tensor that requires a gradient", output.name());
  if (grad_output.shape() != output.shape())
    fail("backward: seed gradient has shape {}, '{}' has {}", shape_str(grad_output.shape()), output.name(),
         shape_str(output.shape()));
  if (!eager() && !parameters_->materialized()) parameters_->materialize(*device_);
  retain(output);
  grads_[size_t(output.id())] = grad_output.id();

  for (size_t i = tape_.size(); i-- > 0;) {
    TapeEntry e = tape_[i];  // a copy: backward rules append to the tape while we walk it
    GradList grad_outputs;
    bool any = false;
    for (int out : e.outputs) {
      int g = grads_[size_t(out)];
      grad_outputs.push_back(g < 0 ? Tensor() : Tensor(this, g));
      any |= g >= 0;
    }
    if (!any) continue;
    GradList grad_inputs = e.backward(grad_outputs);
    if (grad_inputs.size() != e.inputs.size())
      fail("backward of '{}' returned {} gradients for {} inputs", e.op, grad_inputs.size(), e.inputs.size());
    for (size_t k = 0; k < e.inputs.size(); ++k) {
      int in = e.inputs[k];
      if (in < 0 || !info(in).requires_grad || !grad_inputs[k].valid()) continue;
      if (grad_inputs[k].shape() != info(in).shape)
        fail("backward of '{}': gradient for input {} ('{}') has shape {}, the input has {}", e.op, k,
             info(in).name, shape_str(grad_inputs[k].shape()), shape_str(info(in).shape));
      accumulate_grad(in, grad_inputs[k]);
    }
  }
  for (size_t id = 0; id < tensors_.size(); ++id) {
    if (tensors_[id].role != TensorRole::Parameter || tensors_[id].view_of >= 0 || grads_[id] < 0) continue;
    grads_[id] = materialize_parameter_grad(Tensor(this, int(id)), Tensor(this, grads_[id])).id();
  }
}

}  // namespace vkp
