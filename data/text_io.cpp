#include "data/text_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cmath>
#include <cstring>

#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp::data {

LineReader::LineReader(std::string path, size_t buffer_bytes) : path_(std::move(path)), buffer_(buffer_bytes) {
  fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) fail(std::strerror(errno));
}

LineReader::~LineReader() {
  if (fd_ >= 0) ::close(fd_);
}

void LineReader::fail(std::string_view message) const {
  if (fd_ < 0) vkp::fail("{}: cannot open: {}", path_, message);
  vkp::fail("{}:{}: {}", path_, line_, message);
}

// Moves the unread tail to the front and reads more; grows the buffer only for a line longer than it.
bool LineReader::refill() {
  if (eof_) return false;
  if (begin_ > 0) {
    std::memmove(buffer_.data(), buffer_.data() + begin_, end_ - begin_);
    end_ -= begin_;
    begin_ = 0;
  }
  if (end_ == buffer_.size()) buffer_.resize(buffer_.size() * 2);
  for (;;) {
    const ssize_t n = ::read(fd_, buffer_.data() + end_, buffer_.size() - end_);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) vkp::fail("{}: read failed after line {}: {}", path_, line_, std::strerror(errno));
    if (n == 0) eof_ = true;
    end_ += size_t(n);
    return n > 0;
  }
}

bool LineReader::next(std::string_view& line) {
  for (;;) {
    const char* start = buffer_.data() + begin_;
    const char* newline = static_cast<const char*>(std::memchr(start, '\n', end_ - begin_));
    if (newline || (eof_ && begin_ < end_)) {
      const size_t length = newline ? size_t(newline - start) : end_ - begin_;
      begin_ += newline ? length + 1 : length;
      line = std::string_view(start, length);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      ++line_;
      return true;
    }
    if (!refill() && begin_ == end_) return false;
  }
}

Columns::Columns(std::string_view text) {
  size_t i = 0;
  while (i < text.size()) {
    const size_t j = std::min(text.find(' ', i), text.size());
    if (j > i) names.emplace_back(text.substr(i, j - i));
    i = j + 1;
  }
  if (names.size() > Fields::kMaxFields) vkp::fail("Columns: {} columns, at most {}", names.size(), Fields::kMaxFields);
  for (const auto& n : names) joined += (joined.empty() ? "" : " ") + n;
}

Fields::Fields(const LineReader& reader, std::string_view line, const Columns& columns, char separator)
    : reader_(reader), columns_(columns) {
  size_t count = 0, i = 0;
  const size_t expected = columns.names.size();
  auto is_space = [](char c) { return c == ' ' || c == '\t'; };
  if (separator == ' ') {
    for (;;) {
      while (i < line.size() && is_space(line[i])) ++i;
      if (i == line.size()) break;
      const size_t j0 = i;
      while (i < line.size() && !is_space(line[i])) ++i;
      if (count < kMaxFields) fields_[count] = line.substr(j0, i - j0);
      ++count;
    }
  } else {
    for (;;) {
      const size_t j = std::min(line.find(separator, i), line.size());
      if (count < kMaxFields) fields_[count] = line.substr(i, j - i);
      ++count;
      if (j == line.size()) break;
      i = j + 1;
    }
  }
  if (count != expected)
    reader.fail(fmt::format("{} fields, expected {} ({}){}", count, expected, columns.joined,
                            count < expected ? ": truncated line" : ""));
}

void Fields::fail(size_t i, std::string_view problem) const {
  reader_.fail(fmt::format("{} \"{}\": {}", columns_.names[i], fields_[i], problem));
}

namespace {

bool parse_real(std::string_view s, double& value) {
  const char* begin = s.data();
  if (!s.empty() && s[0] == '+') ++begin;  // from_chars rejects a leading '+'; some writers emit it
  const auto [end, ec] = std::from_chars(begin, s.data() + s.size(), value);
  return ec == std::errc() && end == s.data() + s.size();
}

}  // namespace

double Fields::real(size_t i) const {
  double value = 0;
  if (!parse_real(fields_[i], value)) fail(i, "not a number");
  if (!std::isfinite(value)) fail(i, std::isnan(value) ? "NaN" : "infinite");
  return value;
}

int64_t Fields::integer(size_t i) const {
  int64_t value = 0;
  const std::string_view s = fields_[i];
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec == std::errc::result_out_of_range) fail(i, "out of the 64-bit integer range");
  if (ec != std::errc() || end != s.data() + s.size()) fail(i, "not an integer");
  return value;
}

int Fields::natural(size_t i) const {
  const int64_t value = integer(i);
  if (value < 0 || value > INT32_MAX) fail(i, fmt::format("{} is outside 0..{}", value, INT32_MAX));
  return int(value);
}

std::vector<double> parse_reals(const Fields& fields, size_t i, size_t expected_count) {
  std::vector<double> values;
  const std::string_view s = fields.text(i);
  size_t k = 0;
  while (k < s.size()) {
    while (k < s.size() && (s[k] == ' ' || s[k] == '\t')) ++k;
    if (k == s.size()) break;
    size_t j = k;
    while (j < s.size() && s[j] != ' ' && s[j] != '\t') ++j;
    double v = 0;
    if (!parse_real(s.substr(k, j - k), v)) fields.fail(i, fmt::format("number {} is not a number", values.size()));
    if (!std::isfinite(v))
      fields.fail(i, fmt::format("number {} is {}", values.size(), std::isnan(v) ? "NaN" : "infinite"));
    values.push_back(v);
    k = j;
  }
  if (values.size() != expected_count)
    fields.fail(i, fmt::format("{} numbers, expected {}", values.size(), expected_count));
  return values;
}

TextWriter::TextWriter(std::string path)
    : path_(std::move(path)), file_(std::make_unique<AtomicFile>(path_)), buffer_(size_t(1) << 20) {}

TextWriter::~TextWriter() = default;  // without close(): the temporary goes, the old file stays

void TextWriter::flush() {
  if (!file_) vkp::fail("{}: written after close()", path_);
  if (used_ > 0) file_->write(buffer_.data(), used_);
  used_ = 0;
}

void TextWriter::reserve(size_t n) {
  if (used_ + n > buffer_.size()) flush();
  if (n > buffer_.size()) buffer_.resize(n);
}

TextWriter& TextWriter::text(std::string_view s) {
  reserve(s.size());
  std::memcpy(buffer_.data() + used_, s.data(), s.size());
  used_ += s.size();
  return *this;
}

TextWriter& TextWriter::ch(char c) {
  reserve(1);
  buffer_[used_++] = c;
  return *this;
}

TextWriter& TextWriter::real(double v) {
  if (!std::isfinite(v)) vkp::fail("{}: refusing to write a non-finite number ({})", path_, v);
  reserve(32);
  const auto r = std::to_chars(buffer_.data() + used_, buffer_.data() + buffer_.size(), v);
  used_ = size_t(r.ptr - buffer_.data());
  return *this;
}

TextWriter& TextWriter::fixed(double v, int decimals) {
  if (!std::isfinite(v)) vkp::fail("{}: refusing to write a non-finite number ({})", path_, v);
  reserve(340 + size_t(decimals));
  const auto r =
      std::to_chars(buffer_.data() + used_, buffer_.data() + buffer_.size(), v, std::chars_format::fixed, decimals);
  used_ = size_t(r.ptr - buffer_.data());
  return *this;
}

TextWriter& TextWriter::integer(int64_t v) {
  reserve(24);
  const auto r = std::to_chars(buffer_.data() + used_, buffer_.data() + buffer_.size(), v);
  used_ = size_t(r.ptr - buffer_.data());
  return *this;
}

void TextWriter::close() {
  if (!file_) return;
  flush();
  file_->commit();
  file_.reset();
}

}  // namespace vkp::data
