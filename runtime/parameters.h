#pragma once
// Parameters of a model, shared by every graph built from it (training step, evaluation step).
// All values live in one buffer, gradients in a second with the same layout, and each optimizer state
// (Adam's m and v, ...) in a buffer of that layout too, so one fused kernel updates a whole group.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "runtime/memory.h"
#include "runtime/tensor.h"

namespace vkp {

class Device;

struct Init {
  enum class Kind { Zeros, Constant, Uniform, Normal, Values };
  Kind kind = Kind::Zeros;
  double a = 0, b = 0;  // Constant: a; Uniform: [a, b); Normal: mean a, std b
  std::vector<float> values;

  static Init zeros() { return {}; }
  static Init constant(double v) { return {Kind::Constant, v, 0, {}}; }
  static Init uniform(double lo, double hi) { return {Kind::Uniform, lo, hi, {}}; }
  static Init normal(double mean, double stddev) { return {Kind::Normal, mean, stddev, {}}; }
  static Init from(std::vector<float> v) { return {Kind::Values, 0, 0, std::move(v)}; }
  // PyTorch's nn.Linear / nn.Conv default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
  static Init fan_in_uniform(int64_t fan_in);
};

class ParameterStore {
 public:
  struct Entry {
    std::string name;
    Shape shape;
    int64_t numel = 0;
    uint64_t offset = 0;  // in floats, within values() / grads() / every state buffer
    Init init;
  };

  explicit ParameterStore(uint64_t seed = 0) : seed_(seed) {}

  // Declares a parameter, or returns the existing one of that name (the shape must match).
  int declare(const std::string& name, const Shape& shape, const Init& init);
  // Allocates the buffers and writes the initial values; after this no new parameter may be declared.
  void materialize(Device& device);
  bool materialized() const { return values_ != nullptr; }

  const std::vector<Entry>& entries() const { return entries_; }
  const Entry& entry(int index) const { return entries_.at(size_t(index)); }
  int find(const std::string& name) const;
  uint64_t total_floats() const { return total_floats_; }

  DeviceBuffer& values() const;
  DeviceBuffer& grads() const;
  // A zero-initialized buffer of the parameters' layout, created on first use (optimizer state).
  DeviceBuffer& state(const std::string& name);
  // The state buffers created so far, by name (sorted).
  std::vector<std::string> state_names() const;

  // The initial values of a parameter, deterministic in (seed, name): independent of declaration order.
  std::vector<float> initial_values(int index) const;
  std::vector<float> read_values(int index) const;
  void write_values(int index, const std::vector<float>& data);
  std::vector<float> read_grads(int index) const;
  // Every parameter's values in the store's layout (BatchNorm statistics included): keep the best epoch's weights
  // and put them back with restore().
  std::vector<float> snapshot() const;
  void restore(const std::vector<float>& snapshot);
  // One parameter's slice of a state buffer: checkpoints store state per parameter, independent of the layout.
  std::vector<float> read_state(const std::string& name, int index) const;
  void write_state(const std::string& name, int index, const std::vector<float>& data);

 private:
  uint64_t seed_;
  uint64_t total_floats_ = 0;
  uint64_t align_floats_ = 4;
  Device* device_ = nullptr;
  std::vector<Entry> entries_;
  std::unique_ptr<DeviceBuffer> values_, grads_;
  std::map<std::string, std::unique_ptr<DeviceBuffer>> states_;
};

}  // namespace vkp
