#pragma once
// Replacing a file atomically: a reader, or the next run after a crash, sees the old contents or all of the new
// ones, never a part. Every output file of vkpose is written this way; errors name the file.
#include <cstddef>
#include <string>
#include <string_view>

namespace vkp {

// The temporary a writer of `path` uses: in the same folder (one file system, so the rename is atomic), ending
// in the same extension (image writers choose the format by it), and unique to the process.
std::string temp_path_beside(const std::string& path);

// Renames `temp_path` over `path`; on failure removes the temporary and throws naming both.
void replace_with(const std::string& temp_path, const std::string& path);

// A file written piecewise into temp_path_beside(path) and renamed over `path` by commit(), after the data is
// flushed and, with `durable`, on disk (fsync: checkpoints and weights, which a power cut must not tear).
// Destroyed without commit() (an error on the way), it removes the temporary and leaves `path` as it was.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path, bool durable = false);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void write(const void* data, size_t bytes);
  void write(std::string_view text) { write(text.data(), text.size()); }
  void commit();
  const std::string& path() const { return path_; }

 private:
  std::string path_, temp_;
  int fd_ = -1;
  bool durable_ = false;
};

// The whole file at once.
void write_file_atomically(const std::string& path, std::string_view bytes, bool durable = false);

}  // namespace vkp
