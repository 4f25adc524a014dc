#include "data/json_doc.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>

#include "data/text_io.h"
#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp::data {

using json = nlohmann::json;

namespace {

constexpr size_t kRecordedDepth = 3;  // "/image/instance/key": deep enough for every BOP file

// A char iterator that reports how far the parser has read, so SAX callbacks know their position.
struct CountingIterator {
  using iterator_category = std::forward_iterator_tag;
  using value_type = char;
  using difference_type = std::ptrdiff_t;
  using pointer = const char*;
  using reference = const char&;
  const char* p = nullptr;
  const char** furthest = nullptr;
  reference operator*() const { return *p; }
  CountingIterator& operator++() {
    ++p;
    if (p > *furthest) *furthest = p;
    return *this;
  }
  CountingIterator operator++(int) {
    CountingIterator old = *this;
    ++*this;
    return old;
  }
  bool operator==(const CountingIterator& o) const { return p == o.p; }
};

}  // namespace

// Builds the DOM and records the line where each key and each container at depth <= kRecordedDepth starts. The
// lexer has consumed exactly the key's closing quote when key() runs and exactly '{' or '[' when start_*() runs.
struct LineTrackingSax {
  JsonDoc& doc;
  const char* begin;
  const char* furthest;
  const char* counted = begin;
  size_t line = 1;
  struct Frame {
    json* value;
    std::string key;  // the pending key of an object
  };
  std::vector<Frame> stack;
  std::vector<std::string> path;
  std::string error;

  size_t current_line() {
    for (; counted < furthest; ++counted)
      if (*counted == '\n') ++line;
    return line;
  }
  std::string pointer_of(const std::vector<std::string>& parts) const {
    std::string s;
    for (const auto& p : parts) s += "/" + p;
    return s;
  }
  void record(const std::string& component) {
    if (path.size() + 1 > kRecordedDepth) return;
    path.push_back(component);
    doc.lines_[pointer_of(path)] = current_line();
    path.pop_back();
  }
  // Places `v` in the current container and returns it; `component` is its path component.
  json* place(json&& v, std::string& component) {
    if (stack.empty()) {
      doc.root_ = std::move(v);
      return &doc.root_;
    }
    Frame& top = stack.back();
    if (top.value->is_array()) {
      component = std::to_string(top.value->size());
      top.value->push_back(std::move(v));
      return &top.value->back();
    }
    component = top.key;
    json& slot = (*top.value)[top.key];
    slot = std::move(v);
    return &slot;
  }
  bool scalar(json&& v) {
    std::string component;
    place(std::move(v), component);
    return true;
  }
  bool open(json&& v) {
    std::string component;
    const bool in_array = !stack.empty() && stack.back().value->is_array();
    json* slot = place(std::move(v), component);
    if (in_array) record(component);
    if (!stack.empty()) path.push_back(component);
    stack.push_back({slot, {}});
    return true;
  }
  bool close() {
    stack.pop_back();
    if (!path.empty() && !stack.empty()) path.pop_back();
    return true;
  }

  bool null() { return scalar(json(nullptr)); }
  bool boolean(bool v) { return scalar(json(v)); }
  bool number_integer(json::number_integer_t v) { return scalar(json(v)); }
  bool number_unsigned(json::number_unsigned_t v) { return scalar(json(v)); }
  bool number_float(json::number_float_t v, const json::string_t&) { return scalar(json(v)); }
  bool string(json::string_t& v) { return scalar(json(v)); }
  bool binary(json::binary_t& v) { return scalar(json(json::binary_t(v))); }
  bool start_object(std::size_t) { return open(json::object()); }
  bool end_object() { return close(); }
  bool start_array(std::size_t) { return open(json::array()); }
  bool end_array() { return close(); }
  bool key(json::string_t& k) {
    stack.back().key = k;
    record(k);
    return true;
  }
  bool parse_error(std::size_t position, const std::string&, const nlohmann::json::exception& e) {
    furthest = begin + position;
    if (position > 0) --furthest;  // nlohmann counts the offending character as read
    const size_t at = current_line();
    std::string what = e.what();
    if (const size_t k = what.find("] "); k != std::string::npos) what = what.substr(k + 2);
    error = fmt::format("{}:{}: JSON syntax error: {}", doc.path_, at, what);
    return false;
  }
};

JsonDoc JsonDoc::read(const std::string& path) {
  JsonDoc doc;
  doc.path_ = path;
  std::ifstream in(path, std::ios::binary);
  if (!in) vkp::fail("{}: cannot open: {}", path, std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  LineTrackingSax sax{doc, text.data(), text.data()};
  const CountingIterator first{text.data(), &sax.furthest}, last{text.data() + text.size(), &sax.furthest};
  if (!json::sax_parse(first, last, &sax) || !sax.error.empty())
    throw Error(sax.error.empty() ? fmt::format("{}: JSON syntax error", path) : sax.error);
  return doc;
}

size_t JsonDoc::line(const std::string& pointer) const {
  std::string p = pointer;
  for (;;) {
    if (auto it = lines_.find(p); it != lines_.end()) return it->second;
    const size_t slash = p.rfind('/');
    if (slash == std::string::npos || p.empty()) return 1;
    p.resize(slash);
  }
}

void JsonDoc::fail(const std::string& pointer, const std::string& message) const {
  vkp::fail("{}:{}: at {}: {}", path_, line(pointer), pointer.empty() ? "/" : pointer, message);
}

const json& JsonDoc::member(const json& object, const std::string& pointer, const std::string& key) const {
  const json* v = optional_member(object, pointer, key);
  if (!v) fail(pointer, fmt::format("missing key \"{}\"", key));
  return *v;
}

const json* JsonDoc::optional_member(const json& object, const std::string& pointer, const std::string& key) const {
  object_at(object, pointer);
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

namespace {
const char* type_of(const json& v) { return v.is_null() ? "null" : v.type_name(); }
}  // namespace

double JsonDoc::number(const json& object, const std::string& pointer, const std::string& key) const {
  const json& v = member(object, pointer, key);
  if (!v.is_number()) fail(pointer + "/" + key, fmt::format("\"{}\" is {}, expected a number", key, type_of(v)));
  if (!std::isfinite(v.get<double>()))
    fail(pointer + "/" + key, fmt::format("\"{}\" is {}, not finite", key, v.dump()));
  return v.get<double>();
}

int64_t JsonDoc::integer(const json& object, const std::string& pointer, const std::string& key) const {
  const json& v = member(object, pointer, key);
  if (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(INT64_MAX))
    fail(pointer + "/" + key, fmt::format("\"{}\" is {}, out of the 64-bit integer range", key, v.dump()));
  if (v.is_number_integer()) return v.get<int64_t>();
  if (v.is_number_float() && std::floor(v.get<double>()) == v.get<double>()) {
    // Whole floats such as 3.0 are integers; beyond +-2^63 they are not representable.
    if (std::abs(v.get<double>()) >= 9.2233720368547758e18)
      fail(pointer + "/" + key, fmt::format("\"{}\" is {}, out of the 64-bit integer range", key, v.dump()));
    return int64_t(v.get<double>());
  }
  fail(pointer + "/" + key, fmt::format("\"{}\" is {}, expected an integer", key, v.dump()));
}

int JsonDoc::natural(const json& object, const std::string& pointer, const std::string& key) const {
  const int64_t v = integer(object, pointer, key);
  if (v < 0 || v > INT32_MAX) fail(pointer + "/" + key, fmt::format("\"{}\" is {}, outside 0..{}", key, v, INT32_MAX));
  return int(v);
}

std::vector<double> JsonDoc::numbers(const json& object, const std::string& pointer, const std::string& key,
                                     size_t count) const {
  return numbers_of(member(object, pointer, key), pointer + "/" + key, count);
}

std::vector<double> JsonDoc::numbers_of(const json& array, const std::string& pointer, size_t count) const {
  array_at(array, pointer);
  if (array.size() != count) fail(pointer, fmt::format("{} numbers, expected {}", array.size(), count));
  std::vector<double> values;
  values.reserve(count);
  for (const json& v : array) {
    if (!v.is_number()) fail(pointer, fmt::format("element {} is {}, expected a number", values.size(), type_of(v)));
    if (!std::isfinite(v.get<double>()))
      fail(pointer, fmt::format("element {} is {}, not finite", values.size(), v.dump()));
    values.push_back(v.get<double>());
  }
  return values;
}

const json& JsonDoc::object_at(const json& value, const std::string& pointer) const {
  if (!value.is_object()) fail(pointer, fmt::format("is {}, expected an object", type_of(value)));
  return value;
}

const json& JsonDoc::array_at(const json& value, const std::string& pointer) const {
  if (!value.is_array()) fail(pointer, fmt::format("is {}, expected an array", type_of(value)));
  return value;
}

int JsonDoc::id_key(const std::string& key, const std::string& what) const {
  int id = 0;
  const auto [end, ec] = std::from_chars(key.data(), key.data() + key.size(), id);
  if (ec != std::errc() || end != key.data() + key.size() || id < 0)
    fail("/" + key, fmt::format("key \"{}\" is not {}", key, what));
  return id;
}

void write_json_lines(const std::string& path, const std::vector<std::pair<std::string, json>>& entries) {
  std::string text = "{";
  for (size_t i = 0; i < entries.size(); ++i) {
    text += i ? ",\n  " : "\n  ";
    text += json(entries[i].first).dump() + ": " + entries[i].second.dump();
  }
  text += entries.empty() ? "}\n" : "\n}\n";
  // Atomically: an interrupted run (vkpose label over a long sequence) never leaves a truncated annotation file.
  write_file_atomically(path, text);
}

json finite_json(double v, const std::string& what) {
  if (!std::isfinite(v)) vkp::fail("{}: refusing to write a non-finite number ({})", what, v);
  return json(v);
}

}  // namespace vkp::data
