// The ViT encoder of models/vit.h: a depth-2 model (width 12, 3 heads, MLP 20, 6 tokens) against the float64
// reference of eqs. 2-4 in forward and in the gradients of its inputs and class token, the paper's default
// configuration's parameter names and count, and a compiled training step whose loss falls.
#include "models/vit.h"

#include <gtest/gtest.h>

#include <cmath>

#include "layers/linear.h"
#include "layers/module_check.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "reference/transformer_ref.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

const VitConfig kSmall = {.depth = 2, .width = 12, .mlp_dim = 20, .heads = 3};
// Heads of 8, as ViT's 64 a multiple of 8: the attention kernels the benchmark model runs.
const VitConfig kTrain = {.depth = 2, .width = 16, .mlp_dim = 24, .heads = 2};

TEST(VisionTransformer, SmallModelMatchesReference) {
  const int64_t batch = 2, tokens = 6;
  Graph g(device(), Graph::Mode::Eager);
  VisionTransformer vit(g, "vit", kSmall);
  ParamMap p = randomize_parameters(g, 300);
  std::vector<float> xf = random_floats(size_t(batch * tokens * kSmall.width), 1);
  Values x = to_double(xf);
  Tensor xt = g.constant("tokens", {batch, tokens, kSmall.width}, xf, true);
  VitOutputs out = vit(xt);
  ASSERT_EQ(out.tokens.shape(), (Shape{batch, tokens + 1, kSmall.width}));
  ASSERT_EQ(out.cls.shape(), (Shape{batch, kSmall.width}));
  ref::VitDims dims{batch, tokens, kSmall.depth, kSmall.width, kSmall.mlp_dim, kSmall.heads};
  auto reference = [&] { return ref::vit(p, "vit.", x, dims); };
  Values want = reference();
  size_t at = 0;
  std::vector<float> got = g.read(out.tokens);
  EXPECT_LE(max_relative_error(got, want, &at), 1e-4) << "token element " << at;
  Values want_cls;
  for (int64_t n = 0; n < batch; ++n)
    want_cls.insert(want_cls.end(), want.begin() + n * (tokens + 1) * 12, want.begin() + (n * (tokens + 1) + 1) * 12);
  EXPECT_LE(max_relative_error(g.read(out.cls), want_cls), 1e-4);

  // Gradients of the patch tokens, the class token and the last block's MLP through the whole stack.
  std::vector<float> w = random_floats(size_t(out.tokens.numel()), 9);
  g.backward_from(out.tokens, g.constant("dy", out.tokens.shape(), w));
  auto objective = [&] { return weighted_sum(reference(), w); };
  expect_gradient(g, xt, x, objective, "tokens");
  expect_gradient(g, vit.cls_token.token, p["vit.cls_token"], objective, "cls_token");
  expect_gradient(g, vit.blocks[1].linear2.weight, p["vit.blocks.1.linear2.weight"], objective, "linear2.weight");
  expect_gradient(g, vit.norm.weight, p["vit.norm.weight"], objective, "norm.weight");
}

// RMTrack's defaults: 14 blocks of width 384, MLP 1152, 6 heads; the parameters are the paper model's.
TEST(VisionTransformer, DefaultsAreThePapers) {
  Graph g(device(), Graph::Mode::Capture);
  VisionTransformer vit(g, "backbone", {});
  EXPECT_EQ(vit.blocks.size(), 14u);
  EXPECT_EQ(vit.config.width, 384);
  EXPECT_EQ(vit.blocks[0].self_attn.num_heads, 6);
  EXPECT_EQ(vit.blocks[13].linear1.weight.shape(), (Shape{1152, 384}));
  EXPECT_EQ(vit.blocks[13].linear1.weight.name(), "backbone.blocks.13.linear1.weight");
  EXPECT_EQ(vit.cls_token.token.name(), "backbone.cls_token");
  EXPECT_EQ(vit.norm.weight.name(), "backbone.norm.weight");
  int64_t count = 0;
  for (Tensor t : g.parameter_tensors()) count += t.numel();
  const int64_t c = 384, m = 1152;
  const int64_t block = (3 * c * c + 3 * c) + (c * c + c) + (m * c + m) + (c * m + c) + 4 * c;
  EXPECT_EQ(count, 14 * block + c + 2 * c);  // blocks, class token, final norm
  expect_error([&] { VisionTransformer(g, "bad", {.width = 10, .heads = 3}); }, {"bad", "10", "3"});
}

// Patch tokens -> ViT -> a linear head on the class token -> MSE against fixed targets: Adam reduces the loss
// in a compiled step.
TEST(VisionTransformer, CompiledStepTrains) {
  auto store = std::make_shared<ParameterStore>(21);
  Graph g(device(), Graph::Mode::Capture, store);
  const int64_t batch = 4, tokens = 5;
  VisionTransformer vit(g, "vit", kTrain);
  Linear head(g, "head", kTrain.width, 3);
  Tensor x = g.input("tokens", {batch, tokens, kTrain.width});
  Tensor target = g.input("target", {batch, 3});
  Tensor loss = mse_loss(head(vit(x).cls), target);
  g.backward(loss);
  Adam adam(g, {.lr = 1e-2});
  CompiledStep step = g.compile();
  step.upload(x, random_floats(size_t(batch * tokens * kTrain.width), 1));
  step.upload(target, random_floats(size_t(batch * 3), 2));
  std::vector<float> losses;
  for (int i = 0; i < 40; ++i) {
    step.run();
    losses.push_back(step.read_scalar(loss));
    ASSERT_TRUE(std::isfinite(losses.back())) << "step " << i;
  }
  EXPECT_LT(losses.back(), 0.2f * losses.front()) << "first " << losses.front() << " last " << losses.back();
}

}  // namespace
}  // namespace vkp::test
