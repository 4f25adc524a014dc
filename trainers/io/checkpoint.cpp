#include "trainers/io/checkpoint.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "layers/optimizers.h"
#include "runtime/error.h"
#include "runtime/parameters.h"

namespace vkp {

namespace {

using json = nlohmann::json;

constexpr const char* kFormat = "vkpose.checkpoint";
constexpr uint64_t kFormatVersion = 1;
const std::string kParamPrefix = "param/";
const std::string kStatePrefix = "state/";
const std::string kExtraPrefix = "extra.";

std::string state_key(const std::string& state, const std::string& parameter) {
  return kStatePrefix + state + "/" + parameter;
}

std::string source_name(const SafeTensorsFile& file) {
  return file.source.empty() ? std::string("an in-memory safetensors file") : "'" + file.source + "'";
}

void require_materialized(const ParameterStore& store, const std::string& what) {
  if (!store.materialized())
    fail("{}: the parameter store is not allocated yet (build the graph and call backward() or compile() first)", what);
}

// The store's parameters matched against the file's tensors, before anything is written.
struct Match {
  LoadReport report;
  std::vector<std::pair<int, const SafeTensor*>> tensors;  // store index, file tensor
};

Match match_parameters(const ParameterStore& store, const SafeTensorsFile& file, const std::string& prefix) {
  Match m;
  std::set<std::string> names;
  for (size_t i = 0; i < store.entries().size(); ++i) {
    const ParameterStore::Entry& e = store.entry(int(i));
    names.insert(e.name);
    auto it = file.tensors.find(prefix + e.name);
    if (it == file.tensors.end())
      m.report.missing.push_back(e.name);
    else if (it->second.shape != e.shape)
      m.report.mismatched.push_back({e.name, e.shape, it->second.shape});
    else
      m.tensors.emplace_back(int(i), &it->second);
  }
  for (const auto& [name, tensor] : file.tensors)
    if (name.starts_with(prefix) && !names.count(name.substr(prefix.size())))
      m.report.unexpected.push_back(name.substr(prefix.size()));
  return m;
}

std::string prefix_note(const std::string& prefix) {
  return prefix.empty() ? "" : fmt::format(" (file names carry the prefix '{}')", prefix);
}

const std::string& metadata_at(const SafeTensorsFile& file, const std::string& key) {
  auto it = file.metadata.find(key);
  if (it == file.metadata.end()) fail("checkpoint {}: metadata '{}' is missing", source_name(file), key);
  return it->second;
}

uint64_t metadata_u64(const SafeTensorsFile& file, const std::string& key) {
  const std::string& text = metadata_at(file, key);
  uint64_t value = 0;
  auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size())
    fail("checkpoint {}: metadata '{}' is '{}', not a non-negative integer", source_name(file), key, text);
  return value;
}

struct StateSlice {
  std::string state;
  int parameter;
  const SafeTensor* tensor;
};

// The file's slice of every (state buffer of the store, parameter); an Error lists every slice missing or
// mis-shaped and every state tensor of the file the store has no place for.
std::vector<StateSlice> match_states(const std::string& path, const ParameterStore& store,
                                     const SafeTensorsFile& file) {
  const std::vector<std::string> names = store.state_names();
  std::vector<StateSlice> slices;
  std::vector<std::string> problems;
  for (const std::string& state : names)
    for (size_t i = 0; i < store.entries().size(); ++i) {
      const ParameterStore::Entry& e = store.entry(int(i));
      const std::string key = state_key(state, e.name);
      auto it = file.tensors.find(key);
      if (it == file.tensors.end())
        problems.push_back("missing " + key);
      else if (it->second.shape != e.shape)
        problems.push_back(
            fmt::format("{} has shape {}, the store {}", key, shape_str(it->second.shape), shape_str(e.shape)));
      else
        slices.push_back({state, int(i), &it->second});
    }
  for (const auto& [key, tensor] : file.tensors) {
    if (!key.starts_with(kStatePrefix)) continue;
    const std::string rest = key.substr(kStatePrefix.size());
    const size_t slash = rest.find('/');
    if (slash == std::string::npos || std::find(names.begin(), names.end(), rest.substr(0, slash)) == names.end() ||
        store.find(rest.substr(slash + 1)) < 0)
      problems.push_back("unexpected " + key);
  }
  if (!problems.empty())
    fail("checkpoint '{}' does not match the optimizer state of the model: {}", path, fmt::join(problems, ", "));
  return slices;
}

void diff_json(const json& saved, const json& current, const std::string& where, std::vector<std::string>& out) {
  if (saved.is_object() && current.is_object()) {
    auto field = [&](const std::string& key) { return where.empty() ? key : where + "." + key; };
    for (const auto& [key, value] : saved.items()) {
      if (!current.contains(key))
        out.push_back(fmt::format("{}: {} in the checkpoint, absent now", field(key), value.dump()));
      else
        diff_json(value, current[key], field(key), out);
    }
    for (const auto& [key, value] : current.items())
      if (!saved.contains(key))
        out.push_back(fmt::format("{}: absent in the checkpoint, {} now", field(key), value.dump()));
  } else if (saved != current) {
    out.push_back(fmt::format("{}: {} in the checkpoint, {} now", where.empty() ? "config" : where, saved.dump(),
                              current.dump()));
  }
}

// A tensor's values for a parameter or optimizer state: floating point only (an integer tensor under a parameter's
// name is a wrong file, not a number to convert), every value finite. Checked before anything is written, so a bad
// file leaves the store as it was. `source` names the file.
std::vector<float> checked_values(const SafeTensor& t, const std::string& name, const std::string& source) {
  static const std::set<std::string> kFloating = {"F64", "F32", "F16", "BF16", "F8_E4M3", "F8_E5M2"};
  if (!kFloating.count(t.dtype))
    fail("{}: tensor '{}' is {}; parameters and optimizer state are floating point", source, name, t.dtype);
  std::vector<float> values = t.to_f32();
  for (size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      fail("{}: tensor '{}' holds {} at element {}", source, name, std::isnan(values[i]) ? "NaN" : "an infinity", i);
  return values;
}

}  // namespace

std::string LoadReport::problems() const {
  std::vector<std::string> parts;
  if (!missing.empty()) parts.push_back(fmt::format("missing: {}", fmt::join(missing, ", ")));
  if (!unexpected.empty()) parts.push_back(fmt::format("unexpected: {}", fmt::join(unexpected, ", ")));
  if (!mismatched.empty()) {
    std::vector<std::string> shapes;
    for (const Mismatch& m : mismatched)
      shapes.push_back(fmt::format("{} (store {}, file {})", m.name, shape_str(m.expected), shape_str(m.found)));
    parts.push_back(fmt::format("shape mismatch: {}", fmt::join(shapes, ", ")));
  }
  return fmt::format("{}", fmt::join(parts, "; "));
}

LoadReport load_parameters(ParameterStore& store, const SafeTensorsFile& file, const LoadOptions& options) {
  require_materialized(store, "load_parameters from " + source_name(file));
  Match m = match_parameters(store, file, options.prefix);
  if (options.strict && !m.report.complete())
    fail("load_parameters from {}: the file does not match the model's parameters{}: {}", source_name(file),
         prefix_note(options.prefix), m.report.problems());
  std::vector<std::pair<int, std::vector<float>>> values;
  for (const auto& [index, tensor] : m.tensors)
    values.emplace_back(index, checked_values(*tensor, store.entry(index).name, source_name(file)));
  for (auto& [index, v] : values) {
    store.write_values(index, v);
    m.report.loaded.push_back(store.entry(index).name);
  }
  return m.report;
}

void save_parameters(const ParameterStore& store, const std::string& path,
                     const std::map<std::string, std::string>& metadata) {
  require_materialized(store, "save_parameters to '" + path + "'");
  SafeTensorsFile file;
  file.metadata = metadata;
  for (size_t i = 0; i < store.entries().size(); ++i) {
    const ParameterStore::Entry& e = store.entry(int(i));
    file.tensors[e.name] = SafeTensor::from_f32(e.shape, store.read_values(int(i)));
  }
  file.write(path);
}

void save_checkpoint(const std::string& path, const ParameterStore& store, const Optimizer* optimizer,
                     const CheckpointInfo& info) {
  require_materialized(store, "save_checkpoint to '" + path + "'");
  SafeTensorsFile file;
  const std::vector<std::string> states = store.state_names();
  for (size_t i = 0; i < store.entries().size(); ++i) {
    const ParameterStore::Entry& e = store.entry(int(i));
    file.tensors[kParamPrefix + e.name] = SafeTensor::from_f32(e.shape, store.read_values(int(i)));
    for (const std::string& state : states)
      file.tensors[state_key(state, e.name)] = SafeTensor::from_f32(e.shape, store.read_state(state, int(i)));
  }
  auto& meta = file.metadata;
  meta["format"] = kFormat;
  meta["format_version"] = std::to_string(kFormatVersion);
  meta["step"] = std::to_string(info.step);
  meta["epoch"] = std::to_string(info.epoch);
  meta["config"] = info.config_json;
  for (const auto& [key, value] : info.extra) meta[kExtraPrefix + key] = value;
  if (optimizer) {
    meta["optimizer"] = optimizer_name(optimizer->kind());
    meta["optimizer.steps"] = std::to_string(optimizer->steps());
    json lrs = json::array();  // doubles print in their shortest round-trip form, so they come back exact
    for (size_t g = 0; g < optimizer->group_count(); ++g) lrs.push_back(optimizer->group_lr(g));
    meta["optimizer.lr"] = lrs.dump();
  }
  file.write(path);
}

CheckpointInfo load_checkpoint(const std::string& path, ParameterStore& store, Optimizer* optimizer,
                               const std::string& expected_config_json) {
  const SafeTensorsFile file = SafeTensorsFile::read(path);
  auto format = file.metadata.find("format");
  if (format == file.metadata.end() || format->second != kFormat)
    fail("checkpoint '{}': not a vkpose checkpoint (metadata 'format' is {}, expected '{}')", path,
         format == file.metadata.end() ? "absent" : "'" + format->second + "'", kFormat);
  const uint64_t version = metadata_u64(file, "format_version");
  if (version != kFormatVersion)
    fail("checkpoint '{}': format version {}, this build reads version {}", path, version, kFormatVersion);

  CheckpointInfo info;
  info.step = metadata_u64(file, "step");
  info.epoch = metadata_u64(file, "epoch");
  info.config_json = metadata_at(file, "config");
  for (const auto& [key, value] : file.metadata)
    if (key.starts_with(kExtraPrefix)) info.extra[key.substr(kExtraPrefix.size())] = value;
  if (!expected_config_json.empty()) check_same_config(path, info.config_json, expected_config_json);

  require_materialized(store, "load_checkpoint '" + path + "'");
  Match params = match_parameters(store, file, kParamPrefix);
  if (!params.report.complete())
    fail("checkpoint '{}' does not match the model's parameters: {}", path, params.report.problems());

  // Optimizer: the store's state buffers (its optimizers created them) must be exactly the checkpoint's.
  std::vector<StateSlice> states;
  std::vector<double> lrs;
  uint64_t optimizer_steps = 0;
  if (optimizer) {
    const std::string kind = optimizer_name(optimizer->kind());
    auto saved_kind = file.metadata.find("optimizer");
    if (saved_kind == file.metadata.end())
      fail("checkpoint '{}' holds no optimizer state; resuming {} needs it", path, kind);
    if (saved_kind->second != kind)
      fail("checkpoint '{}' was written by optimizer '{}', resuming with '{}'", path, saved_kind->second, kind);
    optimizer_steps = metadata_u64(file, "optimizer.steps");
    try {
      lrs = json::parse(metadata_at(file, "optimizer.lr")).get<std::vector<double>>();
    } catch (const json::exception& e) {
      fail("checkpoint '{}': metadata 'optimizer.lr' is not a list of numbers: {}", path, e.what());
    }
    if (lrs.size() != optimizer->group_count())
      fail("checkpoint '{}' has learning rates for {} parameter groups, the optimizer has {}", path, lrs.size(),
           optimizer->group_count());
    states = match_states(path, store, file);
  }

  const std::string source = "checkpoint '" + path + "'";
  std::vector<std::pair<int, std::vector<float>>> values;
  for (const auto& [index, tensor] : params.tensors)
    values.emplace_back(index, checked_values(*tensor, store.entry(index).name, source));
  std::vector<std::vector<float>> state_values;
  for (const StateSlice& slice : states)
    state_values.push_back(checked_values(*slice.tensor, store.entry(slice.parameter).name + " state", source));
  for (auto& [index, v] : values) store.write_values(index, v);
  if (optimizer) {
    for (size_t i = 0; i < states.size(); ++i) store.write_state(states[i].state, states[i].parameter, state_values[i]);
    optimizer->set_steps(optimizer_steps);
    for (size_t g = 0; g < lrs.size(); ++g) optimizer->set_group_lr(g, lrs[g]);
  }
  return info;
}

void check_same_config(const std::string& path, const std::string& saved_json, const std::string& current_json) {
  json saved, current;
  try {
    saved = json::parse(saved_json);
  } catch (const json::exception& e) {
    fail("checkpoint '{}': its config is not valid JSON: {}", path, e.what());
  }
  try {
    current = json::parse(current_json);
  } catch (const json::exception& e) {
    fail("checkpoint '{}': the current config is not valid JSON: {}", path, e.what());
  }
  std::vector<std::string> differences;
  diff_json(saved, current, "", differences);
  if (!differences.empty())
    fail("checkpoint '{}' was written with a different config: {}", path, fmt::join(differences, "; "));
}

}  // namespace vkp
