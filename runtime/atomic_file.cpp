#include "runtime/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "runtime/error.h"

namespace vkp {

std::string temp_path_beside(const std::string& path) {
  const std::filesystem::path p(path);
  // The process id keeps two writers of the same file (two runs into one folder) off each other's temporary.
  const std::string name = ".tmp" + std::to_string(::getpid()) + "." + p.filename().string();
  return (p.parent_path() / name).string();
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

void write_file_atomically(const std::string& path, std::string_view bytes, bool durable) {
  AtomicFile file(path, durable);
  file.write(bytes);
  file.commit();
}

}  // namespace vkp
