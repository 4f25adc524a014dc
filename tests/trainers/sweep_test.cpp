// Hyper-parameter grids: axis parsing and its errors, the cartesian expansion, point names, the metrics file round
// trip, and the ranking table (best first, diverged runs last). The command itself runs as the CTest
// `cli.sweep_mlp` (tests/CMakeLists.txt).
#include "trainers/tools/sweep.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "test_support.h"

namespace vkp::test {
namespace {

TEST(Sweep, ParsesAxesAndRefusesMalformedOnes) {
  const GridAxis a = parse_grid_axis("lr=1e-3,1e-4,3e-5");
  EXPECT_EQ(a.key, "lr");
  EXPECT_EQ(a.values, (std::vector<std::string>{"1e-3", "1e-4", "3e-5"}));
  EXPECT_EQ(parse_grid_axis("optimizer=adadelta").values, (std::vector<std::string>{"adadelta"}));
  expect_error([] { parse_grid_axis("lr"); }, {"'lr'", "key=value"});
  expect_error([] { parse_grid_axis("=1,2"); }, {"not an option name"});
  expect_error([] { parse_grid_axis("--lr=1"); }, {"not an option name"});
  expect_error([] { parse_grid_axis("lr="); }, {"no values"});
  expect_error([] { parse_grid_axis("lr=1,,2"); }, {"empty value"});
  expect_error([] { parse_grid_axis("lr=1,2,"); }, {"empty value"});
  expect_error([] { parse_grid_axis("batch=32,50,32"); }, {"repeats", "'32'"});
}

TEST(Sweep, ExpandsTheCartesianProductLastAxisFastest) {
  const auto points = expand_grid({parse_grid_axis("filters=64,128"), parse_grid_axis("activation=tanh,linear"),
                                   parse_grid_axis("batch=32,50,100")});
  ASSERT_EQ(points.size(), 12u);
  EXPECT_EQ(points[0], (std::map<std::string, std::string>{{"filters", "64"}, {"activation", "tanh"}, {"batch", "32"}}));
  EXPECT_EQ(points[1].at("batch"), "50");
  EXPECT_EQ(points[3].at("activation"), "linear");
  EXPECT_EQ(points[6].at("filters"), "128");
  std::set<std::map<std::string, std::string>> distinct(points.begin(), points.end());
  EXPECT_EQ(distinct.size(), 12u);
  EXPECT_EQ(expand_grid({}).size(), 1u);  // no axis: the command once, as given
  expect_error([] { expand_grid({parse_grid_axis("lr=1"), parse_grid_axis("lr=2")}); }, {"'lr' twice"});
  EXPECT_EQ(grid_point_name({{"lr", "1e-3"}, {"batch", "32"}}), "batch-32_lr-1e-3");
  EXPECT_EQ(grid_point_name({{"data", "a/b c"}}), "data-a_b_c");
  EXPECT_EQ(grid_point_name({}), "default");
}

class SweepFiles : public TempDirTest {};

TEST_F(SweepFiles, MetricsRoundTripAndBadFilesAreNamed) {
  const std::string p = path("sub/run.json");
  write_run_metrics(p, {{"loss", 0.25}, {"acc", 0.5}, {"diverged", std::nan("")}});
  const auto m = read_run_metrics(p);
  EXPECT_EQ(m.at("loss"), 0.25);
  EXPECT_EQ(m.at("acc"), 0.5);
  EXPECT_TRUE(std::isnan(m.at("diverged")));
  for (const auto& e : std::filesystem::directory_iterator(path("sub")))  // no temporary left beside it
    EXPECT_EQ(e.path().filename().string(), "run.json");
  std::ofstream(path("bad.json")) << "[1, 2]";
  expect_error([&] { read_run_metrics(path("bad.json")); }, {"bad.json", "not a JSON object"});
  std::ofstream(path("text.json")) << R"({"loss": "low"})";
  expect_error([&] { read_run_metrics(path("text.json")); }, {"text.json", "'loss'"});
  expect_error([&] { read_run_metrics(path("none.json")); }, {"none.json"});
}

TEST(Sweep, TableRanksBestFirstAndPutsDivergedRunsLast) {
  std::vector<SweepRow> rows = {{{{"lr", "1"}}, {{"loss", 0.5}, {"acc", 0.1}}},
                                {{{"lr", "2"}}, {{"loss", std::nan("")}, {"acc", 0.0}}},
                                {{{"lr", "3"}}, {{"loss", 0.2}, {"acc", 0.3}}}};
  const std::string low = format_sweep_table(rows, "loss", false);
  EXPECT_LT(low.find("   1            3"), low.find("   2            1")) << low;
  EXPECT_LT(low.find("   2            1"), low.find("   3            2")) << low;
  const std::string high = format_sweep_table(rows, "acc", true);
  EXPECT_LT(high.find("   1            3"), high.find("   2            1")) << high;
  EXPECT_NE(high.find("acc (max)"), std::string::npos) << high;
  rows[0].metrics.erase("loss");
  expect_error([&] { format_sweep_table(rows, "loss", false); }, {"lr-1", "no 'loss'", "acc"});
}

// Ranking by a test-split figure would select the point on the test split: refused, naming the validation figure.
TEST(Sweep, RefusesToRankByATestSplitFigure) {
  expect_error([] { check_sweep_metric("test_add_accuracy"); }, {"test_add_accuracy", "val_add_accuracy"});
  const std::vector<SweepRow> rows = {{{{"lr", "1"}}, {{"test_add_accuracy", 0.5}, {"val_add_accuracy", 0.4}}}};
  expect_error([&] { format_sweep_table(rows, "test_add_accuracy", true); }, {"test-split figure"});
  EXPECT_NE(format_sweep_table(rows, "val_add_accuracy", true).find("val_add_accuracy (max)"), std::string::npos);
  check_sweep_metric("final_loss");  // a training figure
}

}  // namespace
}  // namespace vkp::test
