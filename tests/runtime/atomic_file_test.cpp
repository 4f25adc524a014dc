// The one atomic file write: a committed file replaces the old one whole; an abandoned or failed one leaves the
// old file and no temporary behind, with errors that name the file.
#include "runtime/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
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

// A full disk, simulated by a file-size limit (the write then fails with EFBIG where a full disk gives ENOSPC):
// the error names the file, the old file stays whole and no temporary is left.
TEST_F(AtomicFileTest, AWriteThatRunsOutOfSpaceLeavesTheOldFile) {
  write_file_atomically(path("metrics.json"), "old");
  rlimit old_limit{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit small = old_limit;
  small.rlim_cur = 4096;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  expect_error([&] { write_file_atomically(path("metrics.json"), std::string(100000, 'x')); },
               {path("metrics.json"), "writing"});
  ::setrlimit(RLIMIT_FSIZE, &old_limit);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_EQ(contents("metrics.json"), "old");
  EXPECT_EQ(files(), std::vector<std::string>{"metrics.json"});
}

// A run killed mid-write leaves its temporary (`.tmp<pid>.<name>`); the next durable write of the same file removes
// it, and leaves a live process's temporary and another file's alone.
TEST_F(AtomicFileTest, ADurableWriteRemovesTheTemporariesOfDeadProcesses) {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // reaped: its pid names no process now
  const std::string dead = ".tmp" + std::to_string(child) + ".m.ckpt";
  const std::string live = ".tmp" + std::to_string(::getppid()) + ".m.ckpt";
  const std::string other = ".tmp" + std::to_string(child) + ".other.ckpt";
  for (const std::string& name : {dead, live, other}) write_file_atomically(path(name), "partial");
  write_file_atomically(path("m.ckpt"), "not durable");
  EXPECT_EQ(files().size(), 4u);  // a plain write does not look
  write_file_atomically(path("m.ckpt"), "whole", true);
  std::vector<std::string> expected = {live, other, "m.ckpt"};
  std::sort(expected.begin(), expected.end());
  EXPECT_EQ(files(), expected);
  EXPECT_EQ(contents("m.ckpt"), "whole");
}

}  // namespace
}  // namespace vkp::test
