// The foundation's acceptance example: an MLP trained by a recorded-and-replayed step.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

#include "test_support.h"
#include "trainers/tools/mlp_example.h"

namespace vkp {
namespace {

MlpConfig small_config() {
  MlpConfig c;
  c.hidden = 32;
  c.batch = 32;
  c.samples = 512;
  c.steps = 600;
  c.lr = 1e-2f;
  c.seed = 3;
  return c;
}

TEST(Mlp, LossFallsBelowOnePercentOfInitial) {
  MlpResult r = train_mlp(test::device(), small_config());
  ASSERT_EQ(r.losses.size(), 600u);
  float best_tail = *std::min_element(r.losses.end() - 20, r.losses.end());
  EXPECT_LT(best_tail, 0.01f * r.losses.front()) << "initial " << r.losses.front() << ", final " << r.losses.back();
  EXPECT_LT(r.arena_bytes, r.unplanned_bytes);  // the planner reused memory
}

TEST(Mlp, SameSeedGivesBitIdenticalLosses) {
  MlpConfig c = small_config();
  c.steps = 60;
  MlpResult a = train_mlp(test::device(), c);
  MlpResult b = train_mlp(test::device(), c);
  ASSERT_EQ(a.losses.size(), b.losses.size());
  for (size_t i = 0; i < a.losses.size(); ++i)
    ASSERT_EQ(std::memcmp(&a.losses[i], &b.losses[i], sizeof(float)), 0) << "step " << i;
  c.seed = 4;
  MlpResult other = train_mlp(test::device(), c);
  EXPECT_NE(other.losses[5], a.losses[5]);  // the seed matters
}

}  // namespace
}  // namespace vkp
