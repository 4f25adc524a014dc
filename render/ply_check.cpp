// The strict PLY checker that runs before assimp (see ply_check.h). Each rule stands for something assimp 5.2's
// PLY reader does not check; the comments say what it would do instead.
#include "render/ply_check.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <vector>

#include "runtime/error.h"

namespace vkp {

namespace {

// More entries than this in one element would overflow assimp's 32-bit counts and our 32-bit indices.
constexpr size_t kMaxElementCount = size_t(INT32_MAX);
constexpr size_t kNone = size_t(-1);

struct ScalarType {
  std::string_view name;
  int bytes = 0;
  char kind = 0;  // 'i' signed, 'u' unsigned, 'f' floating point
};

// The names assimp knows; with any other, it drops the property and misreads every entry after it.
std::optional<ScalarType> scalar_type(std::string_view name) {
  static constexpr ScalarType kTypes[] = {
      {"char", 1, 'i'},  {"int8", 1, 'i'},    {"uchar", 1, 'u'},  {"uint8", 1, 'u'},
      {"short", 2, 'i'}, {"int16", 2, 'i'},   {"ushort", 2, 'u'}, {"uint16", 2, 'u'},
      {"int", 4, 'i'},   {"int32", 4, 'i'},   {"uint", 4, 'u'},   {"uint32", 4, 'u'},
      {"float", 4, 'f'}, {"float32", 4, 'f'}, {"double", 8, 'f'}, {"float64", 8, 'f'}};
  for (const ScalarType& t : kTypes)
    if (t.name == name) return t;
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

// Splits on spaces and tabs, the only separators assimp skips.
void split(std::string_view line, std::vector<std::string_view>& tokens) {
  tokens.clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
}

// The header's lines, each ending in "\n" or "\r\n", all within kMaxPlyHeaderBytes. assimp reads the header
// line by line until it sees end_header, and loops forever when the file ends first; a control character is a
// line end to it, and one not followed by "\n" sends its line reader past its buffer.
class HeaderLines {
 public:
  HeaderLines(const std::string& name, std::string_view bytes) : name_(name), bytes_(bytes) {}

  std::string_view next() {
    const size_t end = bytes_.find('\n', offset_);
    if (end == std::string_view::npos && bytes_.size() <= kMaxPlyHeaderBytes)
      fail("mesh '{}': PLY header not terminated by end_header (the file ends after {} bytes, in header line {})",
           name_, bytes_.size(), number_ + 1);
    if (end == std::string_view::npos || end >= kMaxPlyHeaderBytes)
      fail("mesh '{}': PLY header not terminated by end_header within its first {} KiB", name_,
           kMaxPlyHeaderBytes / 1024);
    line_ = bytes_.substr(offset_, end - offset_);
    offset_ = end + 1;
    ++number_;
    ends_in_cr_ = !line_.empty() && line_.back() == '\r';
    if (ends_in_cr_) line_.remove_suffix(1);
    for (char c : line_)
      if ((static_cast<unsigned char>(c) < 0x20 && c != '\t') || c == 0x7f)
        bad(fmt::format("control character 0x{:02x} (binary data in the header?)", static_cast<unsigned char>(c)));
    return line_;
  }

  [[noreturn]] void bad(std::string_view what) const {
    std::string shown(line_.substr(0, 80));
    for (char& c : shown)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
    fail("mesh '{}': PLY header line {} (\"{}\"): {}", name_, number_, shown, what);
  }
  size_t number() const { return number_; }
  size_t offset() const { return offset_; }
  bool ends_in_cr() const { return ends_in_cr_; }

 private:
  const std::string& name_;
  std::string_view bytes_;
  std::string_view line_;
  size_t offset_ = 0, number_ = 0;
  bool ends_in_cr_ = false;
};

// A decimal count: digits only (assimp stops at anything else and takes what it read).
std::optional<size_t> element_count(std::string_view token) {
  uint64_t n = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), n);
  if (ec != std::errc() || end != token.data() + token.size() || token[0] == '-' || n > kMaxElementCount)
    return std::nullopt;
  return size_t(n);
}

void parse_element(HeaderLines& in, const std::vector<std::string_view>& t, Header& h) {
  if (t.size() != 3) in.bad("expected \"element <name> <count>\"");
  const auto count = element_count(t[2]);
  if (!count) in.bad(fmt::format("the count is not a whole number up to {}", kMaxElementCount));
  for (const Element& e : h.elements)
    if (e.name == t[1]) in.bad(fmt::format("a second element '{}'", t[1]));
  // assimp keeps only the last strip of a tristrips element, and takes "element TextureFile" for a file name.
  if (t[1] == "tristrips") in.bad("tristrips are not read; write the triangles as an element 'face'");
  if (t[1] == "TextureFile") in.bad("an element named TextureFile (assimp reads it as a texture file name)");
  h.elements.push_back({std::string(t[1]), *count, {}});
}

void parse_property(HeaderLines& in, const std::vector<std::string_view>& t, Header& h) {
  if (h.elements.empty()) in.bad("a property before any element");
  Property p;
  if (t.size() == 5 && t[1] == "list") {
    p.count = scalar_type(t[2]);
    const auto item = scalar_type(t[3]);
    if (!p.count || p.count->kind == 'f') in.bad("a list's count type must be an integer type (uchar, int, ...)");
    if (!item) in.bad(fmt::format("unknown list item type '{}'", t[3]));
    p.type = *item;
    p.name = std::string(t[4]);
  } else if (t.size() == 3 && t[1] != "list") {
    const auto type = scalar_type(t[1]);
    if (!type) in.bad(fmt::format("unknown property type '{}'", t[1]));
    p.type = *type;
    p.name = std::string(t[2]);
  } else {
    in.bad("expected \"property <type> <name>\" or \"property list <count type> <item type> <name>\"");
  }
  Element& e = h.elements.back();
  for (const Property& q : e.properties)
    if (q.name == p.name) in.bad(fmt::format("a second property '{}' in element '{}'", p.name, e.name));
  e.properties.push_back(std::move(p));
}

Header parse_header(const std::string& name, std::string_view bytes) {
  HeaderLines in(name, bytes);
  std::vector<std::string_view> t;
  split(in.next(), t);
  if (t.size() != 1 || t[0] != "ply") fail("mesh '{}': not a PLY file (its first line is not \"ply\")", name);
  Header h;
  // assimp looks for the format on the second line only.
  split(in.next(), t);
  if (t.size() != 3 || t[0] != "format")
    in.bad("the second line must be \"format <ascii|binary_little_endian|binary_big_endian> 1.0\"");
  if (t[1] == "ascii")
    h.format = Format::Ascii;
  else if (t[1] == "binary_little_endian")
    h.format = Format::BinaryLittleEndian;
  else if (t[1] == "binary_big_endian")
    h.format = Format::BinaryBigEndian;
  else
    in.bad(fmt::format("unknown format '{}'", t[1]));
  if (t[2] != "1.0") in.bad(fmt::format("version {}; only 1.0 is read", t[2]));
  bool noted = false;  // a comment or obj_info line since the last element line
  while (true) {
    split(in.next(), t);
    // A blank line ends assimp's reading of an element's properties: the ones after it would be lost.
    if (t.empty()) in.bad("a blank line");
    if (t[0] == "end_header") {
      if (t.size() != 1) in.bad("text after end_header");
      break;
    }
    if (t[0] == "comment" || t[0] == "obj_info") {
      noted = true;
    } else if (t[0] == "element") {
      parse_element(in, t, h);
      noted = false;
    } else if (t[0] == "property") {
      // assimp drops the properties after a comment or obj_info line among them (before the element line or
      // after its last property, such lines are harmless).
      if (noted && !h.elements.empty())
        in.bad(fmt::format("a property after a comment or obj_info line inside element '{}' (assimp drops it)",
                           h.elements.back().name));
      parse_property(in, t, h);
    } else {
      in.bad(fmt::format("unknown keyword '{}'", t[0]));
    }
  }
  // assimp starts a binary body right after the first line-end character, so "\r\n" would shift it by a byte.
  if (h.format != Format::Ascii && in.ends_in_cr())
    in.bad("a binary file's end_header line must end in \"\\n\" alone, not \"\\r\\n\"");
  h.body_offset = in.offset();
  h.body_line = in.number() + 1;
  return h;
}

size_t find_element(const Header& h, std::string_view name) {
  for (size_t i = 0; i < h.elements.size(); ++i)
    if (h.elements[i].name == name) return i;
  return kNone;
}

size_t find_property(const Element& e, std::string_view name) {
  for (size_t k = 0; k < e.properties.size(); ++k)
    if (e.properties[k].name == name) return k;
  return kNone;
}

// The element-level rules; returns the vertex count.
size_t check_layout(const std::string& name, const Header& h) {
  const size_t v = find_element(h, "vertex"), f = find_element(h, "face");
  if (v == kNone) fail("mesh '{}': PLY header has no element 'vertex'", name);
  // assimp needs the vertices first: it sizes the mesh by them before it reads any face.
  if (f != kNone && f < v) fail("mesh '{}': PLY element 'face' comes before element 'vertex'", name);
  const Element& vertex = h.elements[v];
  if (vertex.count == 0) fail("mesh '{}': PLY element 'vertex' has no entries", name);
  for (const char* axis : {"x", "y", "z"}) {
    const size_t k = find_property(vertex, axis);
    if (k == kNone) fail("mesh '{}': PLY element 'vertex' has no property '{}'", name, axis);
    if (vertex.properties[k].count) fail("mesh '{}': PLY vertex property '{}' is a list, not a number", name, axis);
  }
  for (const Element& e : h.elements)
    if (e.count > 0 && e.properties.empty())
      fail("mesh '{}': PLY element '{}' has {} entries but no properties", name, e.name, e.count);
  // assimp reads the count of an element it does not know by name as 0, and so the entries of such an element
  // as the next element's: it may only follow the vertices and faces, after which assimp reads nothing it needs.
  for (size_t i = 0; i < std::max(v, f == kNone ? 0 : f); ++i) {
    const Element& e = h.elements[i];
    if (e.count > 0 && e.name != "vertex" && e.name != "edge" && e.name != "material")
      fail("mesh '{}': PLY element '{}' must follow the vertices and faces (assimp misreads it before them)", name,
           e.name);
  }
  if (f == kNone) return vertex.count;
  const Element& face = h.elements[f];
  const size_t indices = find_property(face, "vertex_indices"), index = find_property(face, "vertex_index");
  if (indices != kNone && index != kNone)
    fail("mesh '{}': PLY element 'face' has both vertex_indices and vertex_index", name);
  const size_t k = indices != kNone ? indices : index;
  if (k == kNone) fail("mesh '{}': PLY element 'face' has no property vertex_indices", name);
  const Property& p = face.properties[k];
  if (!p.count || p.type.kind == 'f')
    fail("mesh '{}': PLY face property '{}' must be a list of integers", name, p.name);
  const size_t tc = find_property(face, "texcoord");
  if (tc != kNone && !face.properties[tc].count) fail("mesh '{}': PLY face property 'texcoord' must be a list", name);
  return vertex.count;
}

// What one element's values must satisfy, however they are stored. Errors name the entry ("face 7") and where
// it is: the body line (ascii) or the entry's first byte (binary).
class Rules {
 public:
  Rules(const std::string& name, const Element& e, size_t vertex_count, bool ascii)
      : name_(name), e_(e), vertex_count_(vertex_count), ascii_(ascii) {
    is_vertex_ = e.name == "vertex";
    if (e.name == "face") {
      index_ = find_property(e, "vertex_indices");
      if (index_ == kNone) index_ = find_property(e, "vertex_index");
      texcoord_ = find_property(e, "texcoord");
    }
  }

  void start_row(size_t row, size_t at) {
    row_ = row;
    at_ = at;
  }

  // The shortest list property k may hold, for the least size a binary body can have.
  size_t min_list_length(size_t k) const { return k == index_ ? 3 : k == texcoord_ ? 6 : 0; }

  void list_length(size_t k, double n) {
    if (k == index_) {
      // assimp asserts on faces of fewer than three corners; long ones are garbage in all likelihood.
      if (n < 3 || n > double(kMaxFaceCorners))
        bad(fmt::format("lists {} corners; 3 to {} are accepted", n, kMaxFaceCorners));
      corners_ = size_t(n);
    } else if (n < 0) {
      bad(fmt::format("property '{}' has list length {}", e_.properties[k].name, n));
    }
    if (k == texcoord_) texcoords_ = size_t(n);
  }

  void value(size_t k, double v) {
    const Property& p = e_.properties[k];
    if (p.type.kind == 'f' && !std::isfinite(v)) {
      const char* what = std::isnan(v) ? "NaN" : "infinite";
      if (is_vertex_ && (p.name == "x" || p.name == "y" || p.name == "z"))
        bad(fmt::format("coordinate {} is {}", p.name, what));
      bad(fmt::format("property '{}' is {}", p.name, what));
    }
    // assimp takes any index: one past the vertices reads outside them, and a negative one wraps around.
    if (k == index_ && !(v >= 0 && v < double(vertex_count_)))
      bad(fmt::format("index {} out of range [0, {})", v, vertex_count_));
  }

  void end_row() {
    if (index_ == kNone) return;
    // assimp reads two texcoord values per corner, as far as the list goes, into the corner's vertex.
    if (texcoord_ != kNone && texcoords_ != 2 * corners_)
      bad(fmt::format("has {} texcoord values for {} corners (two per corner)", texcoords_, corners_));
    triangles_ += corners_ - 2;
  }

  size_t triangles() const { return triangles_; }
  const Element& element() const { return e_; }

  [[noreturn]] void bad(std::string_view what) const {
    fail("mesh '{}': {} {} {} ({} {})", name_, e_.name, row_, what, ascii_ ? "line" : "byte", at_);
  }

 private:
  const std::string& name_;
  const Element& e_;
  size_t vertex_count_;
  bool ascii_;
  bool is_vertex_ = false;
  size_t index_ = kNone, texcoord_ = kNone;
  size_t row_ = 0, at_ = 0, corners_ = 0, texcoords_ = 0, triangles_ = 0;
};

// One ascii value as assimp reads it. Integers: digits with an optional sign, none for the unsigned types (assimp
// cannot skip one there), within the type's range. Floating point: what std::from_chars takes after an optional
// '+' (decimal with an optional exponent; also "nan" and "inf", which the rules refuse), within the type's range.
std::optional<double> ascii_value(std::string_view token, ScalarType type) {
  if (type.kind == 'f') {
    if (token.size() > 1 && token[0] == '+' && token[1] != '-') token.remove_prefix(1);
    double v = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
    if (ec != std::errc() || end != token.data() + token.size()) return std::nullopt;
    if (type.bytes == 4 && std::isfinite(v) && !std::isfinite(float(v))) return std::nullopt;
    return v;
  }
  if (token.size() > 1 && token[0] == '+' && token[1] != '-' && type.kind == 'i') token.remove_prefix(1);
  if (type.kind == 'u' && !token.empty() && token[0] == '-') return std::nullopt;
  int64_t v = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
  if (ec != std::errc() || end != token.data() + token.size()) return std::nullopt;
  const int bits = 8 * type.bytes;
  const int64_t lo = type.kind == 'u' ? 0 : -(int64_t(1) << (bits - 1));
  const int64_t hi = type.kind == 'u' ? (int64_t(1) << bits) - 1 : (int64_t(1) << (bits - 1)) - 1;
  if (v < lo || v > hi) return std::nullopt;
  return double(v);
}

// The body's lines without their line ends. Blank lines may only trail: assimp skips a single blank line after a
// "\n", but reads a second one, or one after a "\r\n", as an entry of zeros and shifts the entries after it.
std::vector<std::string_view> ascii_lines(const std::string& name, std::string_view bytes, const Header& h) {
  std::vector<std::string_view> lines;
  size_t offset = h.body_offset;
  while (offset < bytes.size()) {
    const size_t end = std::min(bytes.find('\n', offset), bytes.size());
    std::string_view line = bytes.substr(offset, end - offset);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    offset = end + 1;
  }
  auto blank = [](std::string_view line) { return line.find_first_not_of(" \t") == std::string_view::npos; };
  while (!lines.empty() && blank(lines.back())) lines.pop_back();
  for (size_t i = 0; i < lines.size(); ++i)
    if (blank(lines[i])) fail("mesh '{}': PLY ascii body line {} is blank", name, h.body_line + i);
  return lines;
}

std::string describe_counts(const Header& h) {
  std::string s;
  for (const Element& e : h.elements) s += fmt::format("{}{} {}", s.empty() ? "" : ", ", e.count, e.name);
  return s;
}

void check_ascii_row(std::string_view line, Rules& rules, std::vector<std::string_view>& tokens) {
  split(line, tokens);
  size_t at = 0;
  auto next = [&](const Property& p, ScalarType type) {
    if (at >= tokens.size())
      rules.bad(fmt::format("has {} values on its line, property '{}' needs more", tokens.size(), p.name));
    const auto v = ascii_value(tokens[at], type);
    if (!v) rules.bad(fmt::format("property '{}': '{}' is not a {} value", p.name, tokens[at], type.name));
    ++at;
    return *v;
  };
  const Element& e = rules.element();
  for (size_t k = 0; k < e.properties.size(); ++k) {
    const Property& p = e.properties[k];
    if (!p.count) {
      rules.value(k, next(p, p.type));
      continue;
    }
    const double n = next(p, *p.count);
    rules.list_length(k, n);
    for (size_t j = 0; j < size_t(n); ++j) rules.value(k, next(p, p.type));
  }
  // assimp reads one entry per line and ignores the rest of it.
  if (at != tokens.size())
    rules.bad(fmt::format("has {} values on its line, its properties take {}", tokens.size(), at));
  rules.end_row();
}

void check_ascii_body(const std::string& name, std::string_view bytes, const Header& h, std::vector<Rules>& rules) {
  const std::vector<std::string_view> lines = ascii_lines(name, bytes, h);
  size_t expected = 0;
  for (const Element& e : h.elements) expected += e.count;
  if (lines.size() != expected)
    fail("mesh '{}': the PLY header declares {} entries ({}), one line each, but the ascii body holds {} lines", name,
         expected, describe_counts(h), lines.size());
  std::vector<std::string_view> tokens;
  size_t i = 0;
  for (Rules& r : rules)
    for (size_t row = 0; row < r.element().count; ++row, ++i) {
      r.start_row(row, h.body_line + i);
      check_ascii_row(lines[i], r, tokens);
    }
}

class BinaryReader {
 public:
  BinaryReader(std::string_view bytes, size_t offset, bool big_endian)
      : bytes_(bytes), offset_(offset), swap_(big_endian != (std::endian::native == std::endian::big)) {}

  bool has(size_t n) const { return n <= bytes_.size() - offset_; }
  size_t offset() const { return offset_; }

  // One value, exact in a double for every PLY type; the caller checked has().
  double read(ScalarType t) {
    unsigned char b[8];
    std::memcpy(b, bytes_.data() + offset_, size_t(t.bytes));
    offset_ += size_t(t.bytes);
    if (swap_) std::reverse(b, b + t.bytes);
    if (t.kind == 'f') return t.bytes == 4 ? as<float>(b) : as<double>(b);
    if (t.kind == 'i') return t.bytes == 1 ? as<int8_t>(b) : t.bytes == 2 ? as<int16_t>(b) : as<int32_t>(b);
    return t.bytes == 1 ? as<uint8_t>(b) : t.bytes == 2 ? as<uint16_t>(b) : as<uint32_t>(b);
  }

 private:
  template <typename T>
  static double as(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof v);
    return double(v);
  }
  std::string_view bytes_;
  size_t offset_;
  bool swap_;
};

// The least the header's counts need, lists at their shortest; exact when there are no lists.
size_t min_body_bytes(const std::vector<Rules>& rules, bool& exact) {
  size_t total = 0;
  exact = true;
  for (const Rules& r : rules) {
    size_t row = 0;
    for (size_t k = 0; k < r.element().properties.size(); ++k) {
      const Property& p = r.element().properties[k];
      row += p.count ? size_t(p.count->bytes) + r.min_list_length(k) * size_t(p.type.bytes) : size_t(p.type.bytes);
      exact = exact && !p.count;
    }
    total += r.element().count * row;
  }
  return total;
}

// assimp reads a binary body without knowing where the file ends (past it lie stale bytes of its buffer), so the
// size must be exactly what the counts need: checked up front for the fixed part, then entry by entry.
void check_binary_body(const std::string& name, std::string_view bytes, const Header& h, std::vector<Rules>& rules) {
  const size_t have = bytes.size() - h.body_offset;
  bool exact = false;
  const size_t least = min_body_bytes(rules, exact);
  if (have < least)
    fail("mesh '{}': PLY binary body is {} bytes, the header's counts ({}) need {}{} (the file is cut short?)", name,
         have, describe_counts(h), exact ? "" : "at least ", least);
  BinaryReader in(bytes, h.body_offset, h.format == Format::BinaryBigEndian);
  for (Rules& r : rules) {
    const Element& e = r.element();
    auto need = [&](size_t n) {
      if (!in.has(n))
        r.bad(fmt::format("needs {} more bytes than the file has (its binary body is {} bytes)",
                          n - (bytes.size() - in.offset()), have));
    };
    for (size_t row = 0; row < e.count; ++row) {
      r.start_row(row, in.offset());
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const Property& p = e.properties[k];
        if (!p.count) {
          need(size_t(p.type.bytes));
          r.value(k, in.read(p.type));
          continue;
        }
        need(size_t(p.count->bytes));
        const double n = in.read(*p.count);
        r.list_length(k, n);
        need(size_t(n) * size_t(p.type.bytes));
        for (size_t j = 0; j < size_t(n); ++j) r.value(k, in.read(p.type));
      }
      r.end_row();
    }
  }
  if (in.offset() != bytes.size())
    fail("mesh '{}': PLY binary body is {} bytes, the header's counts ({}) need {}: {} trailing bytes", name, have,
         describe_counts(h), in.offset() - h.body_offset, bytes.size() - in.offset());
}

}  // namespace

bool looks_like_ply(std::string_view head) {
  if (head.size() < 3) return false;
  for (int i = 0; i < 3; ++i)
    if (std::tolower(static_cast<unsigned char>(head[i])) != "ply"[i]) return false;
  return true;
}

PlySummary check_ply(const std::string& name, std::string_view bytes) {
  const Header h = parse_header(name, bytes);
  const size_t vertex_count = check_layout(name, h);
  const bool ascii = h.format == Format::Ascii;
  std::vector<Rules> rules;
  rules.reserve(h.elements.size());
  for (const Element& e : h.elements) rules.emplace_back(name, e, vertex_count, ascii);
  if (ascii)
    check_ascii_body(name, bytes, h, rules);
  else
    check_binary_body(name, bytes, h, rules);
  PlySummary s;
  s.binary = !ascii;
  s.vertex_count = vertex_count;
  s.body_offset = h.body_offset;
  for (const Rules& r : rules)
    if (r.element().name == "face") s.face_count = r.element().count, s.triangle_count = r.triangles();
  return s;
}

}  // namespace vkp
