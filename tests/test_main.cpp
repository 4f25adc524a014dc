// Test entry point: every test fails when the validation layer reported an error during it, the run fails when
// one is reported after the last test (destroying the shared device), and a run fails when --gtest_filter has a
// pattern that matches no test (a misspelled filter in a CTest variant would otherwise pass, or run less).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "runtime/device.h"

namespace {

class ValidationListener : public testing::EmptyTestEventListener {
  void OnTestStart(const testing::TestInfo&) override { before_ = vkp::Device::validation_error_count().load(); }
  void OnTestEnd(const testing::TestInfo& info) override {
    int errors = vkp::Device::validation_error_count().load() - before_;
    if (errors > 0) ADD_FAILURE() << errors << " Vulkan validation error(s) during " << info.name();
  }
  int before_ = 0;
};

int errors_after_tests = 0;

// Registered before any device exists, so it runs after the shared device's static destructor: errors reported
// there (objects never destroyed, say) belong to no test and fail the run.
void fail_on_errors_at_exit() {
  int errors = vkp::Device::validation_error_count().load() - errors_after_tests;
  if (errors <= 0) return;
  std::fprintf(stderr, "vkpose_tests: %d Vulkan validation error(s) after the last test\n", errors);
  std::fflush(nullptr);
  std::_Exit(1);
}

// gtest's filter patterns: '*' any string, '?' any character.
bool matches(const char* pattern, const char* name) {
  if (*pattern == '\0') return *name == '\0';
  if (*pattern == '*') return matches(pattern + 1, name) || (*name != '\0' && matches(pattern, name + 1));
  return *name != '\0' && (*pattern == '?' || *pattern == *name) && matches(pattern + 1, name + 1);
}

// The positive patterns of --gtest_filter (those before a '-') that match no test, disabled ones included.
std::vector<std::string> unmatched_patterns() {
  std::string filter = GTEST_FLAG_GET(filter);
  std::string positive = filter.substr(0, filter.find('-'));
  std::vector<std::string> unmatched;
  const testing::UnitTest& unit = *testing::UnitTest::GetInstance();
  for (size_t begin = 0; begin <= positive.size();) {
    size_t end = std::min(positive.find(':', begin), positive.size());
    std::string pattern = positive.substr(begin, end - begin);
    begin = end + 1;
    if (pattern.empty()) continue;
    bool found = false;
    for (int s = 0; s < unit.total_test_suite_count() && !found; ++s) {
      const testing::TestSuite& suite = *unit.GetTestSuite(s);
      for (int t = 0; t < suite.total_test_count() && !found; ++t)
        found = matches(pattern.c_str(), (std::string(suite.name()) + "." + suite.GetTestInfo(t)->name()).c_str());
    }
    if (!found) unmatched.push_back(pattern);
  }
  return unmatched;
}

}  // namespace

int main(int argc, char** argv) {
  std::atexit(fail_on_errors_at_exit);
  testing::InitGoogleTest(&argc, argv);
  testing::UnitTest::GetInstance()->listeners().Append(new ValidationListener);
  int status = RUN_ALL_TESTS();
  errors_after_tests = vkp::Device::validation_error_count().load();
  if (GTEST_FLAG_GET(list_tests)) return status;
  int failures = 0;
  for (const std::string& pattern : unmatched_patterns()) {
    std::fprintf(stderr, "vkpose_tests: '%s' of --gtest_filter=%s matches no test\n", pattern.c_str(),
                 GTEST_FLAG_GET(filter).c_str());
    ++failures;
  }
  // Also when the negative patterns leave nothing; one shard of a sharded run may legitimately get no test.
  if (testing::UnitTest::GetInstance()->test_to_run_count() == 0 && std::getenv("GTEST_TOTAL_SHARDS") == nullptr) {
    std::fprintf(stderr, "vkpose_tests: no test to run under --gtest_filter=%s\n", GTEST_FLAG_GET(filter).c_str());
    ++failures;
  }
  return failures > 0 ? 1 : status;
}
