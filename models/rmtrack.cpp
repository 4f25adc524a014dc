#include "models/rmtrack.h"

#include <nlohmann/json.hpp>

#include "layers/ops/correlation.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

namespace {

const RmtrackConfig& checked(const RmtrackConfig& c) {
  if (c.input_size < 8 || c.input_size % 8 != 0)
    fail("Rmtrack: input_size {} must be a positive multiple of 8 (three stride-2 convolutions)", c.input_size);
  if (c.in_channels < 1 || c.stem_channels[0] < 1 || c.stem_channels[1] < 1)
    fail("Rmtrack: in_channels {} and stem channels {}, {} must be positive", c.in_channels, c.stem_channels[0],
         c.stem_channels[1]);
  for (int64_t k : c.stem_kernels)
    if (k < 1 || k % 2 == 0) fail("Rmtrack: stem kernel {} must be a positive odd number", k);
  if (c.correlation_displacement < 0)
    fail("Rmtrack: correlation displacement {} must not be negative", c.correlation_displacement);
  if (c.cost_volume() && c.in_channels != 6)
    fail("Rmtrack: the correlation stem compares two RGB images (6 input channels), not {}", c.in_channels);
  if (!(c.translation_output_scale > 0))
    fail("Rmtrack: translation_output_scale {} must be positive", c.translation_output_scale);
  return c;
}

Conv2dOptions stride2(int64_t kernel) { return Conv2dOptions::square(2, int(kernel / 2)); }

}  // namespace

RmtrackConfig RmtrackConfig::demo() {
  RmtrackConfig c;
  c.input_size = 64;
  c.stem_channels = {32, 64};
  c.vit.depth = 2;
  c.vit.width = 128;
  c.vit.mlp_dim = 384;
  c.vit.heads = 4;
  return c;
}

std::string rmtrack_config_json(const RmtrackConfig& c) {
  return nlohmann::json{{"input_size", c.input_size},
                        {"in_channels", c.in_channels},
                        {"stem_channels", c.stem_channels},
                        {"stem_kernels", c.stem_kernels},
                        {"vit_depth", c.vit.depth},
                        {"vit_width", c.vit.width},
                        {"vit_mlp_dim", c.vit.mlp_dim},
                        {"vit_heads", c.vit.heads},
                        {"vit_dropout", c.vit.dropout},
                        {"translation_output_scale", c.translation_output_scale},
                        {"flow_head", c.flow_head},
                        {"pose_from_patches", c.pose_from_patches},
                        {"correlation_displacement", c.correlation_displacement}}
      .dump();
}

RmtrackConfig rmtrack_config_from_json(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) fail("rmtrack: model config is not a JSON object: {}", text);
  RmtrackConfig c;
  try {
    c.input_size = j.at("input_size").get<int64_t>();
    c.in_channels = j.at("in_channels").get<int64_t>();
    c.stem_channels = j.at("stem_channels").get<std::array<int64_t, 2>>();
    c.stem_kernels = j.value("stem_kernels", std::array<int64_t, 3>{3, 3, 3});  // older checkpoints: 3 x 3
    c.vit.depth = j.at("vit_depth").get<int64_t>();
    c.vit.width = j.at("vit_width").get<int64_t>();
    c.vit.mlp_dim = j.at("vit_mlp_dim").get<int64_t>();
    c.vit.heads = j.at("vit_heads").get<int64_t>();
    c.vit.dropout = j.at("vit_dropout").get<float>();
    c.translation_output_scale = j.at("translation_output_scale").get<double>();
    c.flow_head = j.value("flow_head", false);  // checkpoints before the flow branch have none
    c.pose_from_patches = j.value("pose_from_patches", false);
    c.correlation_displacement = j.value("correlation_displacement", int64_t(0));
  } catch (const nlohmann::json::exception& e) {
    fail("rmtrack: model config {}: {}", text, e.what());
  }
  return c;
}

Rmtrack::Rmtrack(Graph& g, const RmtrackConfig& c)
    : config(checked(c)),
      // The cost-volume stem runs conv1-2 on each RGB image; conv3 takes the matching scores as well.
      conv1(g, "stem.conv1", c.cost_volume() ? 3 : c.in_channels, c.stem_channels[0], c.stem_kernels[0],
            stride2(c.stem_kernels[0]), false),
      conv2(g, "stem.conv2", c.stem_channels[0], c.stem_channels[1], c.stem_kernels[1], stride2(c.stem_kernels[1]),
            false),
      conv3(g, "stem.conv3", c.stem_channels[1] + (c.cost_volume() ? c.correlation_channels() : 0),
            c.vit.width, c.stem_kernels[2], stride2(c.stem_kernels[2]), true),
      bn1(g, "stem.bn1", c.stem_channels[0]),
      bn2(g, "stem.bn2", c.stem_channels[1]),
      vit(g, "vit", c.vit),
      head(g, "head", c.pose_from_patches ? c.tokens() * c.vit.width : c.vit.width, 6) {
  if (c.flow_head) flow.emplace(g, "flow_head", c.vit.width, 2);
}

Tensor Rmtrack::stem(Tensor x) const {
  if (!x.valid() || x.rank() != 4 || x.dim(1) != config.in_channels || x.dim(2) != config.input_size ||
      x.dim(3) != config.input_size)
    fail("Rmtrack: input '{}' has shape {}, expected [N, {}, {}, {}]", x.valid() ? x.name() : "",
         x.valid() ? shape_str(x.shape()) : "(invalid)", config.in_channels, config.input_size, config.input_size);
  Tensor h;
  if (config.cost_volume()) {
    // Both images through conv1-2 as one batch [2N, 3, S, S], so they share the BatchNorm statistics.
    const int64_t n = x.dim(0);
    Tensor f = concat({slice(x, 1, 0, 3), slice(x, 1, 3, 6)}, 0);
    f = relu(bn2(conv2(relu(bn1(conv1(f))))));  // [2N, C2, S/4, S/4]
    const Tensor frame = slice(f, 0, 0, n), rendering = slice(f, 0, n, 2 * n);
    h = concat({correlation(rendering, frame, config.correlation_displacement), rendering}, 1);
  } else {
    h = relu(bn2(conv2(relu(bn1(conv1(x))))));
  }
  h = conv3(h);                           // [N, C, S/8, S/8], no activation: the token embedding
  return transpose(flatten(h, 2), 1, 2);  // [N, S^2/64, C]
}

Tensor Rmtrack::operator()(Tensor x) const { return forward(x).pose; }

Rmtrack::Outputs Rmtrack::forward(Tensor x) const {
  const VitOutputs v = vit(stem(x));
  const int64_t side = config.input_size / 8, tokens = config.tokens();
  Tensor patches;  // [N, T, C]
  if (flow || config.pose_from_patches) patches = slice(v.tokens, 1, 1, 1 + tokens);
  Outputs out{head(config.pose_from_patches ? reshape(patches, {x.dim(0), tokens * config.vit.width}) : v.cls), {}};
  if (flow) {
    out.flow = reshape(transpose((*flow)(patches), 1, 2), {x.dim(0), 2, side, side});  // [N, 2, S/8, S/8]
  }
  return out;
}

}  // namespace vkp
