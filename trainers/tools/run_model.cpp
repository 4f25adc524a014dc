#include "trainers/tools/run_model.h"

#include <algorithm>
#include <optional>

#include "runtime/error.h"
#include "runtime/step.h"
#include "trainers/io/checkpoint.h"
#include "trainers/io/safetensors.h"

namespace vkp {
namespace {

using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

SafeTensor read_input(const std::string& path) {
  SafeTensorsFile file = SafeTensorsFile::read(path);
  auto it = file.tensors.find("input");
  if (it == file.tensors.end()) {
    if (file.tensors.size() != 1) fail("run: {} has {} tensors and none named 'input'", path, file.tensors.size());
    it = file.tensors.begin();
  }
  const SafeTensor& t = it->second;
  if (t.shape.size() != 4 || t.shape[1] != 3)
    fail("run: tensor '{}' of {} has shape {}, expected [N, 3, H, W]", it->first, path, shape_str(t.shape));
  return t;
}

NamedTensors build_model(Graph& g, Tensor image, const RunModelOptions& o, bool fold) {
  const bool last = o.stage.empty();
  if (o.model == "resnet50") {
    ResNet50Config c = o.resnet50;
    c.stop_after = ResNet50Stage::Logits;
    c.fold_batch_norm = fold;
    if (!last) {
      auto stage = parse_resnet50_stage(o.stage);
      if (!stage) fail("run: resnet50 has no stage '{}' (stem, layer1..layer4, pooled, logits)", o.stage);
      c.stop_after = *stage;
    }
    return build_resnet50(g, image, c).named();
  }
  if (o.model == "vgg19") {
    Vgg19Config c = o.vgg19;
    c.stop_after = Vgg19Stage::Logits;
    if (!last) {
      auto stage = parse_vgg19_stage(o.stage);
      if (!stage) fail("run: vgg19 has no stage '{}' (features, fc6, fc7, logits)", o.stage);
      c.stop_after = *stage;
    }
    return build_vgg19(g, image, c).named();
  }
  fail("run: unknown model '{}' (resnet50, vgg19)", o.model);
}

// The classifier sizes of the weights file, so torchvision files of any num_classes (and VGGs with a narrow
// classifier, as lavapipe needs) load: resnet50's fc outputs, vgg19's fc6/fc7 width and classifier outputs.
void sizes_from_weights(RunModelOptions& o, const SafeTensorsFile& weights) {
  auto rows = [&](const std::string& name) -> int64_t {
    auto it = weights.tensors.find(name);
    return it == weights.tensors.end() || it->second.shape.empty() ? 0 : it->second.shape[0];
  };
  if (o.model == "resnet50") {
    if (int64_t classes = rows(o.resnet50.prefix + "fc.weight")) o.resnet50.num_classes = classes;
  } else if (o.model == "vgg19") {
    const std::string& p = o.vgg19.prefix;
    if (int64_t width = rows(p + "classifier.0.weight")) o.vgg19.classifier_width = width;
    if (int64_t classes = rows(p + "classifier.6.weight")) o.vgg19.num_classes = classes;
  }
}

HostTensors to_host(const SafeTensorsFile& file) {
  HostTensors out;
  for (const auto& [name, t] : file.tensors) out[name] = {t.shape, t.to_f32()};
  return out;
}

SafeTensorsFile to_file(const HostTensors& tensors, const std::string& source) {
  SafeTensorsFile file;
  file.source = source;
  for (const auto& [name, t] : tensors) file.tensors[name] = SafeTensor::from_f32(t.shape, t.values);
  return file;
}

// The unfolded model's random initialization (seed 0), from a graph that only declares it, so a folded run
// without weights computes what the unfolded one does.
HostTensors initial_weights(const std::shared_ptr<Device>& device, const Shape& input_shape, const RunModelOptions& o) {
  auto store = std::make_shared<ParameterStore>(0);
  Graph g(device, Graph::Mode::Capture, store);
  g.training = false;
  build_model(g, g.input("input", input_shape), o, false);
  HostTensors out;
  for (size_t i = 0; i < store->entries().size(); ++i)
    out[store->entry(int(i)).name] = {store->entry(int(i)).shape, store->initial_values(int(i))};
  return out;
}

// Strict about what was built: every parameter present with its shape. Tensors of stages after --stage are not
// in the store and are ignored; torchvision's num_batches_tracked is never kept (see BatchNorm2d).
size_t load_weights(ParameterStore& store, const SafeTensorsFile& file, bool whole_model) {
  LoadReport report = load_parameters(store, file, {.strict = false});
  if (!report.missing.empty() || !report.mismatched.empty() || (whole_model && !report.unexpected.empty()))
    fail("run: weights {} do not match the model: {}", file.source, report.problems());
  return report.unexpected.size();
}

}  // namespace

RunModelReport run_model(const std::shared_ptr<Device>& device, const RunModelOptions& options) {
  RunModelOptions o = options;
  SafeTensor input = read_input(o.input_path);
  std::optional<SafeTensorsFile> weights;
  if (!o.weights_path.empty()) {
    weights = SafeTensorsFile::read(o.weights_path);
    std::erase_if(weights->tensors, [](const auto& kv) { return kv.first.ends_with(".num_batches_tracked"); });
    sizes_from_weights(o, *weights);
  }
  const bool want_grads = !o.grad_of.empty();
  const bool fold = o.fold_batch_norm && o.model == "resnet50" && !o.train && !want_grads;

  auto store = std::make_shared<ParameterStore>(0);
  Graph g(device, Graph::Mode::Capture, store);
  g.training = o.train;
  Tensor image = g.constant("input", input.shape, input.to_f32(), want_grads);
  NamedTensors outputs = build_model(g, image, o, fold);
  for (const auto& [name, t] : outputs) g.retain(t);

  if (want_grads) {
    auto it = std::find_if(outputs.begin(), outputs.end(), [&](const auto& kv) { return kv.first == o.grad_of; });
    if (it == outputs.end())
      fail("run: --grad-of '{}' is not an output of {} up to stage '{}'", o.grad_of, o.model, outputs.back().first);
    Tensor out = it->second;
    // d sum(out) / d x: the seed gradient is all ones.
    g.backward_from(out,
                    g.constant("grad_seed." + o.grad_of, out.shape(), std::vector<float>(size_t(out.numel()), 1.0f)));
    g.retain(g.grad(image));
  }
  CompiledStep step = g.compile();

  RunModelReport report;
  report.random_init = !weights.has_value();
  report.folded = fold;
  if (fold) {
    HostTensors unfolded = weights ? to_host(*weights) : initial_weights(device, input.shape, o);
    SafeTensorsFile folded = to_file(fold_resnet50_batch_norm(unfolded), weights ? weights->source : "random init");
    report.weights_ignored = load_weights(*store, folded, o.stage.empty());
  } else if (weights) {
    report.weights_ignored = load_weights(*store, *weights, o.stage.empty());
  }
  step.run();

  SafeTensorsFile result;
  result.metadata = {{"model", o.model},
                     {"stage", outputs.back().first},
                     {"mode", o.train ? "train" : (fold ? "eval, batch norm folded" : "eval")},
                     {"weights", report.random_init ? "random init (seed 0)" : o.weights_path}};
  auto put = [&](const std::string& name, const Shape& shape, const std::vector<float>& values) {
    result.tensors[name] = SafeTensor::from_f32(shape, values);
    report.written.push_back(name);
  };
  for (const auto& [name, t] : outputs) put(name, t.shape(), step.read(t));
  if (want_grads) {
    put("grad/input", input.shape, step.read(g.grad(image)));
    for (Tensor p : g.parameter_tensors()) {
      if (!g.has_parameter_grad(p)) continue;  // running statistics, and parameters after the --grad-of stage
      int index = g.info(p).parameter;
      put("grad/" + p.name(), p.shape(), store->read_grads(index));
    }
  }
  if (o.train)
    for (Tensor p : g.parameter_tensors())
      if (p.name().ends_with(".running_mean") || p.name().ends_with(".running_var"))
        put("updated/" + p.name(), p.shape(), store->read_values(g.info(p).parameter));
  result.write(o.output_path);
  return report;
}

}  // namespace vkp
