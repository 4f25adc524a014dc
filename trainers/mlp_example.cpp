#include "trainers/mlp_example.h"

#include <chrono>
#include <cmath>
#include <numeric>

#include "layers/linear.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/device.h"
#include "runtime/graph.h"
#include "runtime/error.h"
#include "runtime/random.h"
#include "runtime/step.h"

namespace vkp {

namespace {

// Targets come from a fixed random two-layer tanh network, so the MLP can fit them to near zero loss.
struct TeacherData {
  std::vector<float> x, y;
};

TeacherData make_teacher_data(const MlpConfig& c) {
  Rng rng(c.seed, "mlp.teacher");
  const int h = 32;
  std::vector<double> w1(size_t(h) * size_t(c.inputs)), b1(static_cast<size_t>(h)), w2(size_t(c.outputs) * size_t(h));
  for (double& v : w1) v = rng.normal() / std::sqrt(double(c.inputs));
  for (double& v : b1) v = 0.1 * rng.normal();
  for (double& v : w2) v = rng.normal() / std::sqrt(double(h));
  TeacherData d;
  d.x.resize(size_t(c.samples * c.inputs));
  d.y.resize(size_t(c.samples * c.outputs));
  for (float& v : d.x) v = float(rng.uniform(-1, 1));
  std::vector<double> hidden(static_cast<size_t>(h));
  for (int s = 0; s < c.samples; ++s) {
    for (int j = 0; j < h; ++j) {
      double z = b1[size_t(j)];
      for (int i = 0; i < c.inputs; ++i) z += w1[size_t(j * c.inputs + i)] * d.x[size_t(s * c.inputs + i)];
      hidden[size_t(j)] = std::tanh(z);
    }
    for (int o = 0; o < c.outputs; ++o) {
      double z = 0;
      for (int j = 0; j < h; ++j) z += w2[size_t(o * h + j)] * hidden[size_t(j)];
      d.y[size_t(s * c.outputs + o)] = float(z);
    }
  }
  return d;
}

}  // namespace

MlpResult train_mlp(std::shared_ptr<Device> device, const MlpConfig& c,
                    const std::function<void(int, float, double)>& progress) {
  if (c.batch <= 0 || c.batch > c.samples) fail("mlp: batch {} must be in [1, samples = {}]", c.batch, c.samples);
  TeacherData data = make_teacher_data(c);

  Graph g(device, Graph::Mode::Capture, std::make_shared<ParameterStore>(c.seed));
  Tensor x = g.input("x", {c.batch, c.inputs});
  Tensor target = g.input("target", {c.batch, c.outputs});
  Tensor h = x;
  int64_t width = c.inputs;
  for (int l = 0; l < c.hidden_layers; ++l) {
    h = Linear(g, "mlp.hidden" + std::to_string(l), width, c.hidden)(h, Activation::ReLU);
    width = c.hidden;
  }
  Tensor prediction = Linear(g, "mlp.out", width, c.outputs)(h);
  Tensor loss = mse_loss(prediction, target);
  g.backward(loss);
  Adam adam(g, {.lr = c.lr});
  CompiledStep step = g.compile(c.profile);

  MlpResult result;
  result.nodes = step.stats().nodes;
  result.barriers = step.stats().barriers;
  result.arena_bytes = step.stats().arena_bytes;
  result.unplanned_bytes = step.stats().unplanned_bytes;

  // Batches in a shuffled order per epoch, fixed by the seed.
  Rng order_rng(c.seed, "mlp.order");
  std::vector<int> order(size_t(c.samples));
  std::iota(order.begin(), order.end(), 0);
  size_t cursor = order.size();
  std::vector<float> bx(size_t(c.batch * c.inputs)), by(size_t(c.batch * c.outputs));
  double device_ms = 0;
  auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  for (int s = 0; s < c.steps; ++s) {
    for (int b = 0; b < c.batch; ++b) {
      if (cursor == order.size()) {
        for (size_t i = order.size(); i-- > 1;) std::swap(order[i], order[order_rng.below(i + 1)]);
        cursor = 0;
      }
      int sample = order[cursor++];
      std::copy_n(&data.x[size_t(sample * c.inputs)], c.inputs, &bx[size_t(b * c.inputs)]);
      std::copy_n(&data.y[size_t(sample * c.outputs)], c.outputs, &by[size_t(b * c.outputs)]);
    }
    step.upload(x, bx);
    step.upload(target, by);
    step.run();
    float value = step.read_scalar(loss);
    if (!std::isfinite(value)) fail("mlp: loss became {} at step {}", value, s);
    result.losses.push_back(value);
    if (c.profile) device_ms += step.device_ms();
    auto now = std::chrono::steady_clock::now();
    if (progress && (s + 1 == c.steps || std::chrono::duration<double>(now - last_report).count() > 1.0)) {
      double elapsed = std::chrono::duration<double>(now - start).count();
      progress(s + 1, value, (s + 1) / elapsed);
      last_report = now;
    }
  }
  double total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  result.wall_ms_per_step = total_ms / c.steps;
  if (c.profile) {
    result.device_ms_per_step = device_ms / c.steps;
    result.profile_table = CompiledStep::format_profile(step.profile());
  }
  return result;
}

}  // namespace vkp
