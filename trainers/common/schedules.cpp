#include "trainers/common/schedules.h"

#include <algorithm>
#include <cmath>

#include "runtime/error.h"

namespace vkp {

LrSchedule::LrSchedule(double base_lr) : base_lr_(base_lr), lr_(base_lr) {
  if (!(base_lr >= 0)) fail("lr schedule: base learning rate {} is not a non-negative number", base_lr);
}

StepLR::StepLR(double base_lr, int step_size, double gamma)
    : LrSchedule(base_lr), step_size_(step_size), gamma_(gamma) {
  if (step_size <= 0) fail("StepLR: step_size {} must be positive", step_size);
  if (!(gamma >= 0)) fail("StepLR: gamma {} must be non-negative", gamma);
}

double StepLR::step(double) {
  ++epoch_;
  // The closed form, so no rounding accumulates over many epochs.
  lr_ = base_lr_ * std::pow(gamma_, double(epoch_ / step_size_));
  return lr_;
}

MultiplicativeLR::MultiplicativeLR(double base_lr, double factor)
    : MultiplicativeLR(base_lr, [factor](int) { return factor; }) {}

MultiplicativeLR::MultiplicativeLR(double base_lr, std::function<double(int)> factor)
    : LrSchedule(base_lr), factor_(std::move(factor)) {
  if (!factor_) fail("MultiplicativeLR: no factor function given");
}

double MultiplicativeLR::step(double) {
  ++epoch_;
  double f = factor_(epoch_);
  if (!(f >= 0)) fail("MultiplicativeLR: factor {} for epoch {} is not a non-negative number", f, epoch_);
  lr_ *= f;
  return lr_;
}

ReduceLROnPlateau::ReduceLROnPlateau(double base_lr, Options options) : LrSchedule(base_lr), o_(options) {
  if (!(o_.factor >= 0 && o_.factor < 1)) fail("ReduceLROnPlateau: factor {} must lie in [0, 1)", o_.factor);
  if (o_.patience < 0) fail("ReduceLROnPlateau: patience {} is negative", o_.patience);
  if (o_.cooldown < 0) fail("ReduceLROnPlateau: cooldown {} is negative", o_.cooldown);
  if (!(o_.threshold >= 0)) fail("ReduceLROnPlateau: threshold {} is negative", o_.threshold);
  if (!(o_.min_lr >= 0)) fail("ReduceLROnPlateau: min_lr {} is negative", o_.min_lr);
  best_ =
      o_.mode == MetricMode::Min ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
}

bool ReduceLROnPlateau::is_better(double a) const {
  const bool rel = o_.threshold_mode == ThresholdMode::Rel;
  if (o_.mode == MetricMode::Min) return rel ? a < best_ * (1.0 - o_.threshold) : a < best_ - o_.threshold;
  return rel ? a > best_ * (1.0 + o_.threshold) : a > best_ + o_.threshold;
}

double ReduceLROnPlateau::step(double metric) {
  ++epoch_;
  if (is_better(metric)) {  // a NaN metric is never better: it counts as a bad epoch
    best_ = metric;
    bad_epochs_ = 0;
  } else {
    ++bad_epochs_;
  }
  if (in_cooldown()) {
    --cooldown_counter_;
    bad_epochs_ = 0;  // bad epochs during the cooldown are ignored
  }
  if (bad_epochs_ > o_.patience) {
    double reduced = std::max(lr_ * o_.factor, o_.min_lr);
    if (lr_ - reduced > o_.eps) lr_ = reduced;
    cooldown_counter_ = o_.cooldown;
    bad_epochs_ = 0;
  }
  return lr_;
}

EarlyStopping::EarlyStopping(int patience, double min_delta, MetricMode mode)
    : patience_(patience), min_delta_(min_delta), mode_(mode) {
  if (patience < 0) fail("EarlyStopping: patience {} is negative", patience);
  if (!(min_delta >= 0)) fail("EarlyStopping: min_delta {} must be non-negative", min_delta);
  best_ = mode == MetricMode::Min ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
}

bool EarlyStopping::update(double metric) {
  const int epoch = epochs_++;
  improved_ = mode_ == MetricMode::Min ? metric < best_ - min_delta_ : metric > best_ + min_delta_;
  if (improved_) {
    best_ = metric;
    best_epoch_ = epoch;
    wait_ = 0;
  } else {
    ++wait_;
    if (wait_ >= patience_) stop_ = true;
  }
  return stop_;
}

}  // namespace vkp
