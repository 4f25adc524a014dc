#include "runtime/parameters.h"

#include <cmath>

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp {

Init Init::fan_in_uniform(int64_t fan_in) {
  double bound = 1.0 / std::sqrt(double(std::max<int64_t>(fan_in, 1)));
  return uniform(-bound, bound);
}

int ParameterStore::declare(const std::string& name, const Shape& shape, const Init& init) {
  int existing = find(name);
  if (existing >= 0) {
    if (entries_[size_t(existing)].shape != shape)
      fail("parameter '{}' was declared with shape {} and is now asked for with {}", name,
           shape_str(entries_[size_t(existing)].shape), shape_str(shape));
    return existing;
  }
  if (materialized())
    fail("parameter '{}' is declared after the parameters were allocated; declare every parameter before "
         "backward() or compile()",
         name);
  if (init.kind == Init::Kind::Values && int64_t(init.values.size()) != numel(shape))
    fail("parameter '{}': {} initial values for shape {}", name, init.values.size(), shape_str(shape));
  Entry e;
  e.name = name;
  e.shape = shape;
  e.numel = numel(shape);
  e.init = init;
  entries_.push_back(std::move(e));
  return int(entries_.size() - 1);
}

int ParameterStore::find(const std::string& name) const {
  for (size_t i = 0; i < entries_.size(); ++i)
    if (entries_[i].name == name) return int(i);
  return -1;
}

std::vector<float> ParameterStore::initial_values(int index) const {
  const Entry& e = entry(index);
  std::vector<float> v(size_t(e.numel));
  Rng rng(seed_, e.name);
  switch (e.init.kind) {
    case Init::Kind::Zeros: break;
    case Init::Kind::Constant: std::fill(v.begin(), v.end(), float(e.init.a)); break;
    case Init::Kind::Uniform:
      for (float& x : v) x = float(e.init.a + (e.init.b - e.init.a) * rng.uniform());
      break;
    case Init::Kind::Normal:
      for (float& x : v) x = float(e.init.a + e.init.b * rng.normal());
      break;
    case Init::Kind::Values: v = e.init.values; break;
  }
  return v;
}

void ParameterStore::materialize(Device& device) {
  if (materialized()) return;
  device_ = &device;
  // Every entry starts on the device's storage alignment and on a block of 8 floats (the CPU Adam kernel updates
  // whole blocks; the padding holds zeros).
  align_floats_ = std::max<uint64_t>(storage_alignment(device) / 4, 8);
  total_floats_ = 0;
  for (Entry& e : entries_) {
    e.offset = total_floats_;
    total_floats_ += align_up(uint64_t(e.numel), align_floats_);
  }
  uint64_t bytes = std::max<uint64_t>(total_floats_ * 4, 16);
  values_ = std::make_unique<DeviceBuffer>(device, bytes, "parameters");
  grads_ = std::make_unique<DeviceBuffer>(device, bytes, "parameter gradients");
  values_->fill_zero();
  grads_->fill_zero();
  for (size_t i = 0; i < entries_.size(); ++i) {
    std::vector<float> v = initial_values(int(i));
    values_->write(entries_[i].offset * 4, v.data(), v.size() * 4);
  }
}

DeviceBuffer& ParameterStore::values() const {
  if (!values_) fail("parameters are not allocated yet (compile a graph first)");
  return *values_;
}

DeviceBuffer& ParameterStore::grads() const {
  if (!grads_) fail("parameter gradients are not allocated yet (compile a graph first)");
  return *grads_;
}

DeviceBuffer& ParameterStore::state(const std::string& name) {
  auto& slot = states_[name];
  if (!slot) {
    slot = std::make_unique<DeviceBuffer>(*device_, values().size(), "optimizer state " + name);
    slot->fill_zero();
  }
  return *slot;
}

std::vector<std::string> ParameterStore::state_names() const {
  std::vector<std::string> names;
  for (const auto& [name, buffer] : states_) names.push_back(name);
  return names;
}

std::vector<float> ParameterStore::read_state(const std::string& name, int index) const {
  auto it = states_.find(name);
  if (it == states_.end()) fail("optimizer state '{}' does not exist in this parameter store", name);
  const Entry& e = entry(index);
  std::vector<float> v(size_t(e.numel));
  it->second->read(e.offset * 4, v.data(), v.size() * 4);
  return v;
}

void ParameterStore::write_state(const std::string& name, int index, const std::vector<float>& data) {
  if (!materialized()) fail("optimizer state '{}': the parameters are not allocated yet", name);
  const Entry& e = entry(index);
  if (int64_t(data.size()) != e.numel)
    fail("optimizer state '{}' of parameter '{}': {} values written for shape {}", name, e.name, data.size(),
         shape_str(e.shape));
  state(name).write(e.offset * 4, data.data(), data.size() * 4);
}

std::vector<float> ParameterStore::read_values(int index) const {
  const Entry& e = entry(index);
  std::vector<float> v(size_t(e.numel));
  values().read(e.offset * 4, v.data(), v.size() * 4);
  return v;
}

void ParameterStore::write_values(int index, const std::vector<float>& data) {
  const Entry& e = entry(index);
  if (int64_t(data.size()) != e.numel)
    fail("parameter '{}': {} values written for shape {}", e.name, data.size(), shape_str(e.shape));
  values().write(e.offset * 4, data.data(), data.size() * 4);
}

std::vector<float> ParameterStore::snapshot() const {
  std::vector<float> v(static_cast<size_t>(total_floats_));
  if (!v.empty()) values().read(0, v.data(), v.size() * 4);
  return v;
}

void ParameterStore::restore(const std::vector<float>& snapshot) {
  if (snapshot.size() != size_t(total_floats_))
    fail("parameters: a snapshot of {} values restored into a store of {}", snapshot.size(), total_floats_);
  if (!snapshot.empty()) values().write(0, snapshot.data(), snapshot.size() * 4);
}

std::vector<float> ParameterStore::read_grads(int index) const {
  const Entry& e = entry(index);
  std::vector<float> v(size_t(e.numel));
  grads().read(e.offset * 4, v.data(), v.size() * 4);
  return v;
}

}  // namespace vkp
