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

// Removes the temporaries of `path` (temp_path_beside's names) left by processes that no longer run, e.g. killed
// mid-write; returns how many. Another live process's temporary is left alone.
size_t remove_stale_temporaries(const std::string& path);

// Renames `temp_path` over `path`; on failure removes the temporary and throws naming both.
void replace_with(const std::string& temp_path, const std::string& path);

// A file written piecewise into temp_path_beside(path) and renamed over `path` by commit(), after the data is
// flushed and, with `durable`, on disk (fsync: checkpoints and weights, which a power cut must not tear). A durable
// file also removes the stale temporaries of `path` first: those are the large ones a killed run leaves behind.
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

// Makes sure an output can be written before the work that produces it starts: `dir` is made when missing and a
// file is created in it and removed again. Errors say why (a file in the way, no permission, a read-only file
// system) and name the path.
void prepare_output_dir(const std::string& dir);
// The same for the folder of the output file `path` (the current folder when it has none); `path` itself must
// not be a folder.
void prepare_output_file(const std::string& path);

// The whole file at once.
void write_file_atomically(const std::string& path, std::string_view bytes, bool durable = false);

}  // namespace vkp
