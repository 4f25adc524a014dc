// The one atomic file write: a committed file replaces the old one whole; an abandoned or failed one leaves the
// old file and no temporary behind, with errors that name the file.
#include "runtime/atomic_file.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "runtime/error.h"
#include "test_support.h"

namespace vkp::test {
namespace {

class AtomicFileTest : public TempDirTest {
 protected:
  std::string contents(const std::string& name) const {
    std::ifstream f(path(name), std::ios::binary);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  std::vector<std::string> files() const {
    std::vector<std::string> names;
    for (const auto& e : std::filesystem::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
};

TEST_F(AtomicFileTest, CommitReplacesTheFileWhole) {
  write_file_atomically(path("a.txt"), "old contents");
  {
    AtomicFile f(path("a.txt"), true);
    f.write("new ");
    EXPECT_EQ(contents("a.txt"), "old contents");  // nothing visible before commit()
    f.write(std::string_view("contents"));
    f.commit();
  }
  EXPECT_EQ(contents("a.txt"), "new contents");
  EXPECT_EQ(files(), std::vector<std::string>{"a.txt"});
}

TEST_F(AtomicFileTest, AnAbandonedWriteLeavesTheOldFileAndNoTemporary) {
  write_file_atomically(path("a.txt"), "old");
  try {
    AtomicFile f(path("a.txt"));
    f.write("half of the new");
    throw Error("interrupted");
  } catch (const Error&) {
  }
  EXPECT_EQ(contents("a.txt"), "old");
  EXPECT_EQ(files(), std::vector<std::string>{"a.txt"});
}

TEST_F(AtomicFileTest, ErrorsNameTheFile) {
  std::filesystem::create_directory(path("taken"));
  // Renaming over a directory fails after the data is written: the temporary goes away.
  expect_error([&] { write_file_atomically(path("taken"), "x"); }, {path("taken"), "cannot replace"});
  EXPECT_EQ(files(), std::vector<std::string>{"taken"});
  expect_error([&] { write_file_atomically(path("missing/a.txt"), "x"); }, {path("missing/a.txt"), "cannot create"});
  AtomicFile f(path("b.txt"));
  f.commit();
  expect_error([&] { f.write("late"); }, {path("b.txt"), "after commit"});
  EXPECT_EQ(contents("b.txt"), "");
}

}  // namespace
}  // namespace vkp::test
