// Learning-rate schedules and early stopping against sequences worked out by hand from PyTorch's (and
// Keras') definitions.
#include "trainers/common/schedules.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "runtime/error.h"

namespace vkp {
namespace {

// lr() before the first step, then after each step (one metric per step when given).
std::vector<double> lr_sequence(LrSchedule& s, int steps, const std::vector<double>& metrics = {}) {
  std::vector<double> out = {s.lr()};
  for (int i = 0; i < steps; ++i) out.push_back(metrics.empty() ? s.step() : s.step(metrics[size_t(i)]));
  return out;
}

void expect_lrs(const std::vector<double>& got, const std::vector<double>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-12 * std::max(1.0, want[i])) << "epoch " << i;
}

TEST(Schedule, StepLRDecaysEveryStepSize) {
  StepLR s(0.1, 3, 0.5);
  expect_lrs(lr_sequence(s, 7), {0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 0.025, 0.025});
  EXPECT_EQ(s.epoch(), 7);
  StepLR every(1.0, 1);  // gamma defaults to 0.1
  expect_lrs(lr_sequence(every, 3), {1.0, 0.1, 0.01, 0.001});
}

TEST(Schedule, MultiplicativeLRHalvesEveryEpoch) {
  MultiplicativeLR s(0.8, 0.5);
  expect_lrs(lr_sequence(s, 4), {0.8, 0.4, 0.2, 0.1, 0.05});
  // PyTorch's lr_lambda form: the factor of epoch e (1-based after the step).
  MultiplicativeLR f(1.0, [](int epoch) { return epoch <= 2 ? 1.0 : 0.9; });
  expect_lrs(lr_sequence(f, 4), {1.0, 1.0, 1.0, 0.9, 0.81});
}

TEST(Schedule, ReduceLROnPlateauMinWithPatience) {
  // patience 2: the third epoch in a row without improvement reduces lr, and the count restarts.
  ReduceLROnPlateau s(1.0, {.factor = 0.5, .patience = 2});
  std::vector<double> loss = {1.0, 0.9, 0.95, 0.91, 0.92, 0.93, 0.94, 0.95, 0.5};
  expect_lrs(lr_sequence(s, 9, loss), {1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.25, 0.25});
  EXPECT_EQ(s.best(), 0.5);
  EXPECT_EQ(s.bad_epochs(), 0);
}

TEST(Schedule, ReduceLROnPlateauRelativeThreshold) {
  // rel, threshold 0.1: better only below best * 0.9. 0.95 and 0.91 are not improvements over 1.0.
  ReduceLROnPlateau s(1.0, {.factor = 0.1, .patience = 1, .threshold = 0.1});
  expect_lrs(lr_sequence(s, 4, {1.0, 0.95, 0.91, 0.85}), {1.0, 1.0, 1.0, 0.1, 0.1});
  EXPECT_EQ(s.best(), 0.85);
}

TEST(Schedule, ReduceLROnPlateauAbsoluteMaxMode) {
  // max mode, abs threshold 0.05: better only above best + 0.05.
  ReduceLROnPlateau s(1.0, {.mode = MetricMode::Max,
                            .factor = 0.5,
                            .patience = 0,
                            .threshold = 0.05,
                            .threshold_mode = ReduceLROnPlateau::ThresholdMode::Abs});
  expect_lrs(lr_sequence(s, 4, {0.5, 0.6, 0.62, 0.7}), {1.0, 1.0, 1.0, 0.5, 0.5});
}

TEST(Schedule, ReduceLROnPlateauCooldownAndMinLr) {
  // patience 0, cooldown 2, min_lr 0.3: a reduction, then two epochs whose bad results are ignored.
  ReduceLROnPlateau s(1.0, {.factor = 0.5, .patience = 0, .cooldown = 2, .min_lr = 0.3});
  std::vector<double> loss = {1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0};
  // epoch 2: bad -> 0.5, cooldown 2; epochs 3, 4: in cooldown; epoch 5: bad -> max(0.25, 0.3) = 0.3;
  // epochs 6, 7: cooldown; epoch 8 would reduce to 0.3 again, a change below eps: skipped.
  expect_lrs(lr_sequence(s, 8, loss), {1.0, 1.0, 0.5, 0.5, 0.5, 0.3, 0.3, 0.3, 0.3});
  EXPECT_TRUE(s.in_cooldown());
}

TEST(Schedule, ReduceLROnPlateauNaNIsABadEpoch) {
  ReduceLROnPlateau s(1.0, {.factor = 0.5, .patience = 1});
  expect_lrs(lr_sequence(s, 3, {1.0, std::nan(""), std::nan("")}), {1.0, 1.0, 1.0, 0.5});
}

TEST(Schedule, InvalidArgumentsAreErrors) {
  EXPECT_THROW(StepLR(0.1, 0), Error);
  EXPECT_THROW(ReduceLROnPlateau(0.1, {.factor = 1.0}), Error);
  EXPECT_THROW(MultiplicativeLR(-1.0, 0.5), Error);
  EXPECT_THROW(EarlyStopping(-1), Error);
}

TEST(EarlyStop, StopsAfterPatienceEpochsWithoutImprovement) {
  EarlyStopping es(2);
  std::vector<double> loss = {1.0, 0.8, 0.85, 0.7, 0.75, 0.7, 0.9};
  std::vector<bool> stop, improved;
  for (double l : loss) {
    stop.push_back(es.update(l));
    improved.push_back(es.improved());
    if (stop.back()) break;
  }
  // 0.7 at epoch 5 equals the best: not an improvement. Epochs 4 and 5 are bad: stop after epoch 5.
  EXPECT_EQ(stop, (std::vector<bool>{false, false, false, false, false, true}));
  EXPECT_EQ(improved, (std::vector<bool>{true, true, false, true, false, false}));
  EXPECT_EQ(es.best_epoch(), 3);
  EXPECT_EQ(es.best(), 0.7);
  EXPECT_EQ(es.epochs(), 6);
  EXPECT_TRUE(es.should_stop());
}

TEST(EarlyStop, MinDeltaAndMaxMode) {
  // Accuracy must rise by more than 0.01 to count.
  EarlyStopping es(2, 0.01, MetricMode::Max);
  EXPECT_EQ(es.best_epoch(), -1);
  EXPECT_FALSE(es.update(0.50));
  EXPECT_FALSE(es.update(0.505));  // +0.005: not enough
  EXPECT_FALSE(es.update(0.52));   // +0.02 over the best 0.50: improvement, wait resets
  EXPECT_EQ(es.best_epoch(), 2);
  EXPECT_FALSE(es.update(0.525));
  EXPECT_EQ(es.wait(), 1);
  EXPECT_TRUE(es.update(0.529));
  EXPECT_EQ(es.best_epoch(), 2);
  EXPECT_DOUBLE_EQ(es.best(), 0.52);
}

TEST(EarlyStop, ZeroPatienceStopsAtTheFirstBadEpochAndNaNIsBad) {
  EarlyStopping es(0);
  EXPECT_FALSE(es.update(1.0));
  EXPECT_FALSE(es.update(0.5));
  EXPECT_TRUE(es.update(std::nan("")));
  EXPECT_EQ(es.best_epoch(), 1);
}

}  // namespace
}  // namespace vkp
