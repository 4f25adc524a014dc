// PLY vertex positions as stored (see ply.h).
#include "data/ply.h"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <optional>
#include <string_view>

#include "runtime/error.h"

namespace vkp::data {

namespace {

struct ScalarType {
  int bytes = 0;
  char kind = 0;  // 'i' signed, 'u' unsigned, 'f' floating point
};

std::optional<ScalarType> scalar_type(std::string_view name) {
  static const std::pair<std::string_view, ScalarType> kTypes[] = {
      {"char", {1, 'i'}},   {"int8", {1, 'i'}},    {"uchar", {1, 'u'}},  {"uint8", {1, 'u'}},
      {"short", {2, 'i'}},  {"int16", {2, 'i'}},   {"ushort", {2, 'u'}}, {"uint16", {2, 'u'}},
      {"int", {4, 'i'}},    {"int32", {4, 'i'}},   {"uint", {4, 'u'}},   {"uint32", {4, 'u'}},
      {"float", {4, 'f'}},  {"float32", {4, 'f'}}, {"double", {8, 'f'}}, {"float64", {8, 'f'}}};
  for (const auto& [n, t] : kTypes)
    if (n == name) return t;
  return std::nullopt;
}

struct Property {
  std::string name;
  ScalarType type;                  // the value, or a list's items
  std::optional<ScalarType> count;  // set for a list: the type of its length
};

struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> properties;
};

enum class Format { Ascii, BinaryLittleEndian, BinaryBigEndian };

struct Header {
  Format format = Format::Ascii;
  std::vector<Element> elements;
  size_t body_offset = 0;  // the first byte after the end_header line
  size_t body_line = 0;    // its 1-based line number
};

std::vector<std::string_view> tokens_of(std::string_view line) {
  std::vector<std::string_view> tokens;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
  return tokens;
}

// Splits off the next line of `bytes` at `offset` (without "\n" or "\r\n"); false at the end.
bool next_line(std::string_view bytes, size_t& offset, std::string_view& line) {
  if (offset >= bytes.size()) return false;
  const size_t end = bytes.find('\n', offset);
  line = bytes.substr(offset, (end == std::string_view::npos ? bytes.size() : end) - offset);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  offset = end == std::string_view::npos ? bytes.size() : end + 1;
  return true;
}

Header parse_header(const std::string& path, std::string_view bytes) {
  Header h;
  size_t offset = 0, line_number = 0;
  std::string_view line;
  bool format_seen = false;
  auto bad = [&](std::string_view what) { fail("{}:{}: PLY header: {} (\"{}\")", path, line_number, what, line); };
  while (true) {
    if (!next_line(bytes, offset, line)) fail("{}: PLY header: no end_header line", path);
    ++line_number;
    const std::vector<std::string_view> t = tokens_of(line);
    if (line_number == 1) {
      if (t.size() != 1 || t[0] != "ply") fail("{}: not a PLY file (the first line is not \"ply\")", path);
      continue;
    }
    if (t.empty() || t[0] == "comment" || t[0] == "obj_info") continue;
    if (t[0] == "end_header") break;
    if (t[0] == "format") {
      if (t.size() != 3) bad("expected \"format <ascii|binary_little_endian|binary_big_endian> 1.0\"");
      if (t[1] == "ascii")
        h.format = Format::Ascii;
      else if (t[1] == "binary_little_endian")
        h.format = Format::BinaryLittleEndian;
      else if (t[1] == "binary_big_endian")
        h.format = Format::BinaryBigEndian;
      else
        bad("unknown format");
      format_seen = true;
    } else if (t[0] == "element") {
      size_t count = 0;
      if (t.size() != 3) bad("expected \"element <name> <count>\"");
      const auto [end, ec] = std::from_chars(t[2].data(), t[2].data() + t[2].size(), count);
      if (ec != std::errc() || end != t[2].data() + t[2].size()) bad("the element count is not a whole number");
      h.elements.push_back({std::string(t[1]), count, {}});
    } else if (t[0] == "property") {
      if (h.elements.empty()) bad("a property before any element");
      Property p;
      if (t.size() == 5 && t[1] == "list") {
        p.count = scalar_type(t[2]);
        const auto item = scalar_type(t[3]);
        if (!p.count || !item || p.count->kind == 'f') bad("unknown list types");
        p.type = *item;
        p.name = std::string(t[4]);
      } else if (t.size() == 3) {
        const auto type = scalar_type(t[1]);
        if (!type) bad("unknown property type");
        p.type = *type;
        p.name = std::string(t[2]);
      } else {
        bad("expected \"property <type> <name>\" or \"property list <count type> <item type> <name>\"");
      }
      h.elements.back().properties.push_back(p);
    } else {
      bad("unknown header keyword");
    }
  }
  if (!format_seen) fail("{}: PLY header has no format line", path);
  h.body_offset = offset;
  h.body_line = line_number + 1;
  return h;
}

// The positions of x, y and z among the vertex element's properties.
std::array<size_t, 3> xyz_of(const std::string& path, const Element& vertex) {
  std::array<size_t, 3> at{};
  for (int a = 0; a < 3; ++a) {
    const std::string name(1, "xyz"[a]);
    const auto it = std::find_if(vertex.properties.begin(), vertex.properties.end(),
                                 [&](const Property& p) { return p.name == name; });
    if (it == vertex.properties.end()) fail("{}: PLY element 'vertex' has no property '{}'", path, name);
    if (it->count) fail("{}: PLY vertex property '{}' is a list, not a number", path, name);
    at[size_t(a)] = size_t(it - vertex.properties.begin());
  }
  return at;
}

class BinaryBody {
 public:
  BinaryBody(const std::string& path, std::string_view bytes, size_t offset, bool big_endian)
      : path_(path), bytes_(bytes), offset_(offset), swap_(big_endian != (std::endian::native == std::endian::big)) {}

  // Fails before reading past the end, naming the element whose header count asks for the missing bytes.
  void need(size_t n, const Element& e, size_t index) const {
    if (n <= bytes_.size() - offset_) return;
    fail("{}: PLY binary data ends inside element '{}' {} of {} (byte {} of {}, {} more needed): the header's "
         "counts need more data than the file has",
         path_, e.name, index, e.count, offset_, bytes_.size(), n - (bytes_.size() - offset_));
  }

  double read(ScalarType t) {
    unsigned char b[8];
    std::memcpy(b, bytes_.data() + offset_, size_t(t.bytes));
    offset_ += size_t(t.bytes);
    if (swap_) std::reverse(b, b + t.bytes);
    return decode(b, t);
  }

  size_t offset() const { return offset_; }

 private:
  template <typename T>
  static double as(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof v);
    return double(v);
  }
  static double decode(const unsigned char* b, ScalarType t) {
    if (t.kind == 'f') return t.bytes == 4 ? as<float>(b) : as<double>(b);
    if (t.kind == 'i') return t.bytes == 1 ? as<int8_t>(b) : t.bytes == 2 ? as<int16_t>(b) : as<int32_t>(b);
    return t.bytes == 1 ? as<uint8_t>(b) : t.bytes == 2 ? as<uint16_t>(b) : as<uint32_t>(b);
  }
  const std::string& path_;
  std::string_view bytes_;
  size_t offset_;
  bool swap_;
};

std::vector<Eigen::Vector3d> read_binary(const std::string& path, std::string_view bytes, const Header& h) {
  BinaryBody body(path, bytes, h.body_offset, h.format == Format::BinaryBigEndian);
  for (const Element& e : h.elements) {
    const bool is_vertex = e.name == "vertex";
    const std::array<size_t, 3> xyz = is_vertex ? xyz_of(path, e) : std::array<size_t, 3>{};
    const bool fixed = std::none_of(e.properties.begin(), e.properties.end(), [](auto& p) { return p.count; });
    size_t stride = 0;
    for (const Property& p : e.properties) stride += size_t(p.type.bytes);
    // Fixed-size records: the whole element's size against the file's, before reading any of it.
    if (fixed && stride > 0 && e.count > (bytes.size() - body.offset()) / stride)
      fail("{}: PLY element '{}' has {} entries of {} bytes in its header, {} bytes, but the file has {} bytes "
           "after byte {}",
           path, e.name, e.count, stride, e.count * stride, bytes.size() - body.offset(), body.offset());
    std::vector<Eigen::Vector3d> points;
    if (is_vertex) points.reserve(e.count);
    for (size_t i = 0; i < e.count; ++i) {
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& p = e.properties[k];
        if (p.count) {
          body.need(size_t(p.count->bytes), e, i);
          const double n = body.read(*p.count);
          if (n < 0) fail("{}: PLY element '{}' {}: list '{}' has length {}", path, e.name, i, p.name, n);
          body.need(size_t(n) * size_t(p.type.bytes), e, i);
          for (size_t j = 0; j < size_t(n); ++j) body.read(p.type);
          continue;
        }
        body.need(size_t(p.type.bytes), e, i);
        const double value = body.read(p.type);
        for (int a = 0; a < 3; ++a)
          if (is_vertex && k == xyz[size_t(a)]) v[a] = value;
      }
      if (is_vertex && !v.allFinite()) fail("{}: PLY vertex {} is not finite ({} {} {})", path, i, v.x(), v.y(), v.z());
      if (is_vertex) points.push_back(v);
    }
    if (is_vertex) return points;  // what follows the vertices is not needed
  }
  fail("{}: PLY file has no element 'vertex'", path);
}

// One ascii number; Python's float() also takes a leading '+', which from_chars does not.
double ascii_number(std::string_view token, bool& ok) {
  if (token.size() > 1 && token[0] == '+') token.remove_prefix(1);
  double v = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
  ok = ec == std::errc() && end == token.data() + token.size();
  return v;
}

std::vector<Eigen::Vector3d> read_ascii(const std::string& path, std::string_view bytes, const Header& h) {
  size_t offset = h.body_offset, line_number = h.body_line - 1;
  std::string_view line;
  for (const Element& e : h.elements) {
    const bool is_vertex = e.name == "vertex";
    const std::array<size_t, 3> xyz = is_vertex ? xyz_of(path, e) : std::array<size_t, 3>{};
    std::vector<Eigen::Vector3d> points;
    if (is_vertex) points.reserve(e.count);
    for (size_t i = 0; i < e.count; ++i) {
      // One entry per line; blank lines are skipped.
      std::vector<std::string_view> t;
      while (t.empty()) {
        if (!next_line(bytes, offset, line))
          fail("{}: PLY file ends after line {}, inside element '{}' ({} of the header's {} entries read)", path,
               line_number, e.name, i, e.count);
        ++line_number;
        t = tokens_of(line);
      }
      auto number = [&](size_t at, const Property& p) {
        if (at >= t.size())
          fail("{}:{}: PLY element '{}' {}: {} values on the line, property '{}' needs more", path, line_number,
               e.name, i, t.size(), p.name);
        bool ok = false;
        const double v = ascii_number(t[at], ok);
        if (!ok)
          fail("{}:{}: PLY element '{}' {}, property '{}': '{}' is not a number", path, line_number, e.name, i,
               p.name, t[at]);
        return v;
      };
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      size_t at = 0;
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& p = e.properties[k];
        if (p.count) {
          const double n = number(at++, p);
          if (n < 0 || n != std::floor(n))
            fail("{}:{}: PLY element '{}' {}: list '{}' has length {}", path, line_number, e.name, i, p.name, t[at - 1]);
          for (size_t j = 0; j < size_t(n); ++j) number(at++, p);
          continue;
        }
        const double value = number(at++, p);
        for (int a = 0; a < 3; ++a)
          if (is_vertex && k == xyz[size_t(a)]) v[a] = value;
      }
      if (at != t.size())
        fail("{}:{}: PLY element '{}' {}: {} values on the line, its properties take {}", path, line_number, e.name, i,
             t.size(), at);
      if (is_vertex && !v.allFinite())
        fail("{}:{}: PLY vertex {} is not finite ({} {} {})", path, line_number, i, v.x(), v.y(), v.z());
      if (is_vertex) points.push_back(v);
    }
    if (is_vertex) return points;
  }
  fail("{}: PLY file has no element 'vertex'", path);
}

}  // namespace

std::vector<Eigen::Vector3d> read_ply_vertices(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail("{}: cannot open the PLY file", path);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) fail("{}: reading the PLY file failed", path);
  const Header header = parse_header(path, bytes);
  return header.format == Format::Ascii ? read_ascii(path, bytes, header) : read_binary(path, bytes, header);
}

}  // namespace vkp::data
