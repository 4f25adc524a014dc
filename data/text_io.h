#pragma once
// Line-oriented text files for the dataset readers and writers. Reading goes through a fixed buffer, so a file of
// any size (events.txt has tens of millions of lines) is streamed in bounded memory; numbers are parsed with
// std::from_chars and written with std::to_chars (no iostreams per token). Every error names the file and line.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace vkp {
class AtomicFile;
}

namespace vkp::data {

class LineReader {
 public:
  explicit LineReader(std::string path, size_t buffer_bytes = size_t(1) << 20);
  ~LineReader();
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  // The next line without its "\n" or "\r\n"; false at the end of the file. The view lives until the next call.
  bool next(std::string_view& line);
  size_t line_number() const { return line_; }  // 1-based number of the line `next` returned last
  const std::string& path() const { return path_; }
  [[noreturn]] void fail(std::string_view message) const;  // "<path>:<line>: <message>"

 private:
  bool refill();
  std::string path_;
  int fd_ = -1;
  std::vector<char> buffer_;
  size_t begin_ = 0, end_ = 0, line_ = 0;
  bool eof_ = false;
};

// The named columns of a record, given once as "timestamp x y polarity" (names separated by spaces).
struct Columns {
  explicit Columns(std::string_view names);
  std::vector<std::string> names;
  std::string joined;
};

// One record split into exactly the expected columns; a short or long line is an error that names the columns.
// separator ' ' splits on runs of spaces and tabs; any other separator splits on each occurrence.
class Fields {
 public:
  static constexpr size_t kMaxFields = 16;
  Fields(const LineReader& reader, std::string_view line, const Columns& columns, char separator = ' ');

  std::string_view text(size_t i) const { return fields_[i]; }
  double real(size_t i) const;  // finite only: NaN and infinities are errors
  int64_t integer(size_t i) const;
  int natural(size_t i) const;  // a non-negative integer that fits an int (an id): larger values are errors
  [[noreturn]] void fail(size_t i, std::string_view problem) const;  // "<path>:<line>: <column> ...: problem"

 private:
  const LineReader& reader_;
  const Columns& columns_;
  std::string_view fields_[kMaxFields];
};

// Splits `text` (one field holding several numbers, like BOP's "R" column) into finite doubles.
std::vector<double> parse_reals(const Fields& fields, size_t i, size_t expected_count);

// Buffered text output with numbers written by std::to_chars, into a temporary renamed over `path` by close()
// (runtime/atomic_file.h): an error on the way, or a writer destroyed without close(), leaves the old file as it
// was and no partial one. Errors name the file.
class TextWriter {
 public:
  explicit TextWriter(std::string path);
  ~TextWriter();
  TextWriter(const TextWriter&) = delete;
  TextWriter& operator=(const TextWriter&) = delete;

  TextWriter& text(std::string_view s);
  TextWriter& ch(char c);
  TextWriter& real(double v);                 // shortest form that reads back to the same double
  TextWriter& fixed(double v, int decimals);  // e.g. timestamps with 9 decimals, like the Event Camera Dataset
  TextWriter& integer(int64_t v);
  void close();
  const std::string& path() const { return path_; }

 private:
  void reserve(size_t n);
  void flush();
  std::string path_;
  std::unique_ptr<AtomicFile> file_;
  std::vector<char> buffer_;
  size_t used_ = 0;
};

}  // namespace vkp::data
