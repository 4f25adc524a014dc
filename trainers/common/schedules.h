#pragma once
// Learning-rate schedules and early stopping, host side. The trainer calls step() once at the end of each
// epoch and hands lr() to Optimizer::set_lr (it takes effect at the next run, nothing is re-recorded).
// The schedules follow torch.optim.lr_scheduler's definitions; epoch() is PyTorch's last_epoch.
#include <functional>
#include <limits>

namespace vkp {

// Whether a lower (loss) or a higher (accuracy) metric is better.
enum class MetricMode { Min, Max };

class LrSchedule {
 public:
  explicit LrSchedule(double base_lr);
  virtual ~LrSchedule() = default;

  double lr() const { return lr_; }  // for the coming epoch
  double base_lr() const { return base_lr_; }
  int epoch() const { return epoch_; }  // epochs finished
  // Ends an epoch, given its validation metric (only ReduceLROnPlateau reads it); returns the new lr().
  virtual double step(double metric = std::numeric_limits<double>::quiet_NaN()) = 0;

 protected:
  double base_lr_;
  double lr_;
  int epoch_ = 0;
};

// lr = base_lr * gamma^floor(epoch / step_size).
class StepLR : public LrSchedule {
 public:
  StepLR(double base_lr, int step_size, double gamma = 0.1);
  double step(double metric = std::numeric_limits<double>::quiet_NaN()) override;

 private:
  int step_size_;
  double gamma_;
};

// lr *= factor(epoch) at every step (epoch counted after the step, from 1): a constant 0.5 halves it every epoch.
class MultiplicativeLR : public LrSchedule {
 public:
  MultiplicativeLR(double base_lr, double factor);
  MultiplicativeLR(double base_lr, std::function<double(int epoch)> factor);
  double step(double metric = std::numeric_limits<double>::quiet_NaN()) override;

 private:
  std::function<double(int)> factor_;
};

// ReduceLROnPlateau's options, PyTorch's defaults. At namespace scope because a nested struct with member
// initializers cannot be a default argument inside its own class.
struct PlateauOptions {
  enum class ThresholdMode { Rel, Abs };
  MetricMode mode = MetricMode::Min;
  double factor = 0.1;
  int patience = 10;
  double threshold = 1e-4;
  ThresholdMode threshold_mode = ThresholdMode::Rel;
  int cooldown = 0;
  double min_lr = 0.0;
  double eps = 1e-8;
};

// Reduces lr by `factor` once the metric has not improved for more than `patience` epochs, then waits
// `cooldown` epochs before counting again. Improvement is relative (best * (1 -+ threshold)) or absolute
// (best -+ threshold); reductions below min_lr are clamped, and changes smaller than eps are skipped.
class ReduceLROnPlateau : public LrSchedule {
 public:
  using Options = PlateauOptions;
  using ThresholdMode = PlateauOptions::ThresholdMode;

  explicit ReduceLROnPlateau(double base_lr, Options options = {});
  double step(double metric) override;

  double best() const { return best_; }
  int bad_epochs() const { return bad_epochs_; }
  bool in_cooldown() const { return cooldown_counter_ > 0; }

 private:
  bool is_better(double metric) const;

  Options o_;
  double best_;
  int bad_epochs_ = 0;
  int cooldown_counter_ = 0;
};

// Stops training once the metric has not improved by more than min_delta for `patience` epochs in a row
// (Keras' EarlyStopping), and remembers the best epoch.
class EarlyStopping {
 public:
  explicit EarlyStopping(int patience, double min_delta = 0.0, MetricMode mode = MetricMode::Min);

  // Records the metric of the epoch just finished; true when training should stop.
  bool update(double metric);
  bool should_stop() const { return stop_; }
  bool improved() const { return improved_; }     // the last update set a new best (time to save a checkpoint)
  int best_epoch() const { return best_epoch_; }  // 0-based; -1 before the first improvement
  double best() const { return best_; }
  int epochs() const { return epochs_; }
  int wait() const { return wait_; }  // epochs since the best one

 private:
  int patience_;
  double min_delta_;
  MetricMode mode_;
  double best_;
  int best_epoch_ = -1;
  int epochs_ = 0;
  int wait_ = 0;
  bool improved_ = false;
  bool stop_ = false;
};

}  // namespace vkp
