#include "runtime/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <charconv>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "runtime/error.h"

namespace vkp {

std::string temp_path_beside(const std::string& path) {
  const std::filesystem::path p(path);
  // The process id keeps two writers of the same file (two runs into one folder) off each other's temporary.
  const std::string name = ".tmp" + std::to_string(::getpid()) + "." + p.filename().string();
  return (p.parent_path() / name).string();
}

size_t remove_stale_temporaries(const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path p(path);
  const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
  const std::string suffix = "." + p.filename().string();
  std::error_code error;
  size_t removed = 0;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir, error)) {
    const std::string name = entry.path().filename().string();
    if (!name.starts_with(".tmp") || !name.ends_with(suffix) || name.size() <= 4 + suffix.size()) continue;
    const std::string_view digits(name.data() + 4, name.size() - 4 - suffix.size());
    int pid = 0;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), pid);
    if (ec != std::errc() || end != digits.data() + digits.size() || pid <= 0 || pid == ::getpid()) continue;
    if (::kill(pid, 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
    if (fs::remove(entry.path(), error)) ++removed;
  }
  return removed;
}

void replace_with(const std::string& temp_path, const std::string& path) {
  if (std::rename(temp_path.c_str(), path.c_str()) != 0) {
    const int error = errno;
    std::remove(temp_path.c_str());
    fail("{}: cannot replace it with {}: {}", path, temp_path, std::strerror(error));
  }
}

AtomicFile::AtomicFile(std::string path, bool durable)
    : path_(std::move(path)), temp_(temp_path_beside(path_)), durable_(durable) {
  if (durable_) remove_stale_temporaries(path_);
  fd_ = ::open(temp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) fail("{}: cannot create {}: {}", path_, temp_, std::strerror(errno));
}

AtomicFile::~AtomicFile() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(temp_.c_str());
}

void AtomicFile::write(const void* data, size_t bytes) {
  if (fd_ < 0) fail("{}: written after commit()", path_);
  const char* p = static_cast<const char*>(data);
  while (bytes > 0) {
    const ssize_t n = ::write(fd_, p, bytes);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) fail("{}: writing {} failed: {}", path_, temp_, std::strerror(errno));
    p += n;
    bytes -= size_t(n);
  }
}

void AtomicFile::commit() {
  if (fd_ < 0) fail("{}: committed twice", path_);
  // On disk before the rename where it matters, so a crash leaves the old file or the whole new one.
  if (durable_ && ::fsync(fd_) != 0) fail("{}: fsync of {} failed: {}", path_, temp_, std::strerror(errno));
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) {
    const int error = errno;
    ::unlink(temp_.c_str());
    fail("{}: closing {} failed: {}", path_, temp_, std::strerror(error));
  }
  replace_with(temp_, path_);
}

void prepare_output_dir(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) fail("{}: cannot make the folder: {}", dir, error.message());
  if (!fs::is_directory(dir, error)) fail("{}: not a folder", dir);
  const std::string probe = temp_path_beside((fs::path(dir) / "write_probe").string());
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) fail("{}: cannot create a file in it: {}", dir, std::strerror(errno));
  ::close(fd);
  ::unlink(probe.c_str());
}

void prepare_output_file(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code error;
  if (fs::is_directory(path, error)) fail("{}: a folder, not a file", path);
  const fs::path parent = fs::path(path).parent_path();
  try {
    prepare_output_dir(parent.empty() ? "." : parent.string());
  } catch (const Error& e) {
    fail("{}: {}", path, e.what());
  }
}

void write_file_atomically(const std::string& path, std::string_view bytes, bool durable) {
  AtomicFile file(path, durable);
  file.write(bytes);
  file.commit();
}

}  // namespace vkp
