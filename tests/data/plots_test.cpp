// Accuracy-curve and histogram PNGs: the files decode at the requested size and the series are drawn where the
// data puts them.
#include "data/plots.h"

#include <gtest/gtest.h>

#include "data/bop.h"
#include "test_support.h"

namespace vkp {
namespace {

using PlotsTest = test::TempDirTest;

bool blueish(const data::ImageU8& image, int x, int y) {  // the first series' colour, RGB (31, 119, 180)
  const int r = image.at(x, y, 0), b = image.at(x, y, 2);
  return b > r + 60;
}

TEST_F(PlotsTest, AccuracyCurveOfPerfectEstimatesRunsAlongTheTop) {
  data::write_accuracy_curves_png(
      path("curve.png"), {{"perfect", std::vector<double>(50, 0.0)}, {"misses", {1e9, 1e9}}}, 0.1, "ADD threshold (m)");
  const data::ImageU8 image = bop::read_rgb(path("curve.png"));
  ASSERT_EQ(image.width, 640);
  ASSERT_EQ(image.height, 480);
  // The plot area spans x 70..620, y 20 (100%)..430 (0%): perfect estimates sit at 100% for every threshold > 0.
  EXPECT_TRUE(blueish(image, 300, 20));
  EXPECT_TRUE(blueish(image, 600, 20));
  EXPECT_FALSE(blueish(image, 300, 225));
  test::expect_error([&] { data::write_accuracy_curves_png(path("x.png"), {}, 0.1, "x"); },
                     {"x.png", "nothing to plot"});
}

TEST_F(PlotsTest, HistogramBarsReachTheirCounts) {
  // Four values in the first of 10 bins, one in the last (the 7 beyond the range is clamped there).
  data::write_error_histogram_png(path("hist.png"), {{"rotation", {0.1, 0.2, 0.3, 0.4, 7.0}}}, 5.0, 10, "deg");
  const data::ImageU8 image = bop::read_rgb(path("hist.png"));
  ASSERT_EQ(image.width, 640);
  EXPECT_TRUE(blueish(image, 90, 30));    // first bar reaches the top (count 4 of 4)
  EXPECT_TRUE(blueish(image, 600, 400));  // last bar: count 1 of 4, up to y = 430 - 102
  EXPECT_FALSE(blueish(image, 600, 300));
  EXPECT_FALSE(blueish(image, 300, 400));  // empty bins in between
}

}  // namespace
}  // namespace vkp
