#include "trainers/tools/mlp_example.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>

#include "layers/linear.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/gradient_sync.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/common/epoch_order.h"
#include "trainers/io/checkpoint.h"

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

std::string mlp_config_json(const MlpConfig& c) {
  return nlohmann::json{{"inputs", c.inputs},   {"hidden", c.hidden}, {"hidden_layers", c.hidden_layers},
                        {"outputs", c.outputs}, {"batch", c.batch},   {"samples", c.samples},
                        {"lr", c.lr},           {"seed", c.seed},     {"optimizer", "adam"}}
      .dump();
}

MlpResult train_mlp(std::shared_ptr<Device> device, const MlpConfig& c,
                    const std::function<void(int, float, double)>& progress) {
  if (c.batch <= 0 || c.batch > c.samples) fail("mlp: batch {} must be in [1, samples = {}]", c.batch, c.samples);
  if (c.checkpoint_every < 0) fail("mlp: checkpoint_every {} is negative", c.checkpoint_every);
  // Sizes against the device before the host generates any data: the widest activation of a batch is one buffer.
  const uint64_t widest = uint64_t(std::max({c.inputs, c.hidden, c.outputs}));
  const uint64_t batch_bytes = uint64_t(c.batch) * widest * sizeof(float);
  if (batch_bytes > device->profile().max_storage_buffer_range)
    fail("mlp: batch {} x width {} is {} MiB per activation, over the device's {} MiB storage-buffer range", c.batch,
         widest, batch_bytes >> 20, device->profile().max_storage_buffer_range >> 20);
  if (uint64_t(c.samples) * uint64_t(c.inputs + c.outputs) * sizeof(float) > (uint64_t(1) << 32))
    fail("mlp: {} samples of {} + {} values exceed the 4 GiB the example holds in host memory", c.samples, c.inputs,
         c.outputs);
  // Data-parallel: every rank draws the same global batches and takes every ranks-th sample of each (a disjoint
  // share; together the global batch), and the step averages the gradients, so N ranks train as one would.
  World& world = World::get();
  const int ranks = c.data_parallel ? world.size() : 1, rank = c.data_parallel ? world.rank() : 0;
  if (c.batch % ranks != 0)
    fail("mlp: batch {} (the global batch) does not divide among {} ranks", c.batch, ranks);
  const int local_batch = c.batch / ranks;
  TeacherData data = make_teacher_data(c);

  Graph g(device, Graph::Mode::Capture, std::make_shared<ParameterStore>(c.seed));
  g.sync_gradients = c.data_parallel;
  Tensor x = g.input("x", {local_batch, c.inputs});
  Tensor target = g.input("target", {local_batch, c.outputs});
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
  EpochOrder order(c.samples, c.seed, "mlp.order");
  const std::string config_json = mlp_config_json(c);
  if (!c.resume.empty()) {
    CheckpointInfo info = load_checkpoint(c.resume, g.parameters(), &adam, config_json);
    if (info.step >= uint64_t(c.steps))
      fail("mlp: checkpoint '{}' is at step {}; --steps {} (the total) leaves nothing to train", c.resume, info.step,
           c.steps);
    order.restore(info.extra, c.resume);
    result.first_step = int(info.step);
    step.set_runs(info.step);  // random ops (dropout) continue their stream where the checkpoint left it
  }
  double checkpoint_ms = 0;  // kept out of the per-step time
  auto save = [&](int steps_done) {
    if (rank != 0) return;  // rank 0 writes; every rank holds the same parameters
    auto begin = std::chrono::steady_clock::now();
    save_checkpoint(c.checkpoint, g.parameters(), &adam,
                    {.step = uint64_t(steps_done),
                     .epoch = order.epochs_started(),
                     .config_json = config_json,
                     .extra = order.state()});
    checkpoint_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - begin).count();
  };

  std::vector<float> bx(size_t(local_batch * c.inputs)), by(size_t(local_batch * c.outputs));
  double device_ms = 0;
  auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  for (int s = result.first_step; s < c.steps; ++s) {
    const std::vector<int> shard = order.next_shard(c.batch, rank, ranks);
    for (int b = 0; b < local_batch; ++b) {
      const int sample = shard[size_t(b)];
      std::copy_n(&data.x[size_t(sample * c.inputs)], c.inputs, &bx[size_t(b * c.inputs)]);
      std::copy_n(&data.y[size_t(sample * c.outputs)], c.outputs, &by[size_t(b * c.outputs)]);
    }
    step.upload(x, bx);
    step.upload(target, by);
    step.run();
    float value = step.read_scalar(loss);
    if (!std::isfinite(value)) fail("mlp: loss became {} at step {}", value, s);
    if (ranks > 1) value = float(world.average(value, fmt::format("the mean loss of step {}", s + 1)));
    result.losses.push_back(value);
    if (c.profile) device_ms += step.device_ms();
    if (const int every = World::get().gradient_sync.check_sync_every; every > 0 && (s + 1) % every == 0)
      check_parameters_in_sync(g.parameters(), fmt::format("after step {}", s + 1));
    auto now = std::chrono::steady_clock::now();
    if (progress && (s + 1 == c.steps || std::chrono::duration<double>(now - last_report).count() > 1.0)) {
      double elapsed = std::chrono::duration<double>(now - start).count();
      progress(s + 1, value, (s + 1 - result.first_step) / elapsed);
      last_report = now;
    }
    if (!c.checkpoint.empty() && (s + 1 == c.steps || (c.checkpoint_every > 0 && (s + 1) % c.checkpoint_every == 0)))
      save(s + 1);
  }
  const int trained = c.steps - result.first_step;
  double total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  result.wall_ms_per_step = (total_ms - checkpoint_ms) / trained;
  result.final_parameters = g.parameters().snapshot();
  if (c.profile) {
    result.device_ms_per_step = device_ms / trained;
    result.profile_table = CompiledStep::format_profile(step.profile());
  }
  return result;
}

}  // namespace vkp
