#include "trainers/io/safetensors.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp {

static_assert(std::endian::native == std::endian::little, "safetensors data is little-endian and is copied as is");

namespace {

using json = nlohmann::json;

constexpr uint64_t kMaxHeaderBytes = 100'000'000;  // the reference implementation's limit

template <typename T>
T load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

float f16_to_f32(uint16_t h) {
  const uint32_t sign = uint32_t(h & 0x8000u) << 16;
  const uint32_t exponent = (h >> 10) & 0x1fu, mantissa = h & 0x3ffu;
  if (exponent == 0) {  // zero or subnormal: mantissa * 2^-24, exact in float
    float v = std::ldexp(float(mantissa), -24);
    return sign ? -v : v;
  }
  const uint32_t bits = exponent == 0x1f ? sign | 0x7f800000u | (mantissa << 13)  // inf, NaN
                                         : sign | ((exponent + 127 - 15) << 23) | (mantissa << 13);
  return std::bit_cast<float>(bits);
}

// F8_E4M3 is the "FN" variant (PyTorch's float8_e4m3fn): bias 7, no infinities, S.1111.111 is NaN.
float f8_e4m3_to_f32(uint8_t b) {
  const float sign = (b & 0x80) ? -1.0f : 1.0f;
  const int exponent = (b >> 3) & 0xf, mantissa = b & 0x7;
  if (exponent == 15 && mantissa == 7) return std::nanf("");
  if (exponent == 0) return sign * std::ldexp(float(mantissa), -9);
  return sign * std::ldexp(1.0f + float(mantissa) / 8.0f, exponent - 7);
}

template <typename T>
float number(const uint8_t* p) {
  return float(load<T>(p));
}
float f16(const uint8_t* p) { return f16_to_f32(load<uint16_t>(p)); }
float bf16(const uint8_t* p) { return std::bit_cast<float>(uint32_t(load<uint16_t>(p)) << 16); }
float f8_e5m2(const uint8_t* p) { return f16_to_f32(uint16_t(*p << 8)); }  // F16's top byte
float f8_e4m3(const uint8_t* p) { return f8_e4m3_to_f32(*p); }
float boolean(const uint8_t* p) { return *p ? 1.0f : 0.0f; }

struct DTypeInfo {
  const char* name;
  size_t bytes;
  float (*to_f32)(const uint8_t*);
};
// The byte-aligned dtypes of the format (the sub-byte F4/F6 ones are not supported).
constexpr DTypeInfo kDTypes[] = {{"F32", 4, number<float>},   {"F16", 2, f16},
                                 {"BF16", 2, bf16},           {"F64", 8, number<double>},
                                 {"F8_E5M2", 1, f8_e5m2},     {"F8_E4M3", 1, f8_e4m3},
                                 {"I64", 8, number<int64_t>}, {"U64", 8, number<uint64_t>},
                                 {"I32", 4, number<int32_t>}, {"U32", 4, number<uint32_t>},
                                 {"I16", 2, number<int16_t>}, {"U16", 2, number<uint16_t>},
                                 {"I8", 1, number<int8_t>},   {"U8", 1, number<uint8_t>},
                                 {"BOOL", 1, boolean}};

const DTypeInfo* find_dtype(const std::string& name) {
  for (const DTypeInfo& d : kDTypes)
    if (name == d.name) return &d;
  return nullptr;
}

// numel(shape) * element_bytes, or false when it overflows 64 bits.
bool byte_count(const Shape& shape, size_t element_bytes, uint64_t& bytes) {
  uint64_t n = element_bytes;
  for (int64_t d : shape)
    if (d < 0 || __builtin_mul_overflow(n, uint64_t(d), &n)) return false;
  bytes = n;
  return true;
}

std::string offsets_str(uint64_t begin, uint64_t end) { return fmt::format("[{}, {}]", begin, end); }

// The parsed header entry of one tensor.
struct HeaderEntry {
  std::string name, dtype;
  Shape shape;
  uint64_t begin = 0, end = 0;
};

HeaderEntry parse_entry(const std::string& path, const std::string& name, const json& value, uint64_t data_bytes) {
  auto bad = [&](const std::string& what) -> HeaderEntry {
    fail("safetensors file '{}': tensor '{}': {}", path, name, what);
  };
  if (!value.is_object()) return bad("its header entry is not a JSON object");
  HeaderEntry e;
  e.name = name;
  auto dtype = value.find("dtype");
  if (dtype == value.end() || !dtype->is_string()) return bad("no \"dtype\" string");
  e.dtype = dtype->get<std::string>();
  const size_t element_bytes = safetensors_dtype_size(e.dtype);
  if (element_bytes == 0) return bad(fmt::format("unknown dtype '{}'", e.dtype));

  auto shape = value.find("shape");
  if (shape == value.end() || !shape->is_array()) return bad("no \"shape\" array");
  for (const json& d : *shape) {
    if (!d.is_number_unsigned() || d.get<uint64_t>() > uint64_t(INT64_MAX))
      return bad(fmt::format("shape {} is not a list of non-negative integers", shape->dump()));
    e.shape.push_back(d.get<int64_t>());
  }

  auto offsets = value.find("data_offsets");
  if (offsets == value.end() || !offsets->is_array() || offsets->size() != 2 || !(*offsets)[0].is_number_unsigned() ||
      !(*offsets)[1].is_number_unsigned())
    return bad("no \"data_offsets\" pair of non-negative integers");
  e.begin = (*offsets)[0].get<uint64_t>();
  e.end = (*offsets)[1].get<uint64_t>();
  if (e.end < e.begin) return bad(fmt::format("data_offsets {} end before they begin", offsets_str(e.begin, e.end)));
  if (e.end > data_bytes)
    return bad(fmt::format("data_offsets {} run beyond the data section ({} bytes): offsets out of range",
                           offsets_str(e.begin, e.end), data_bytes));
  uint64_t expected = 0;
  if (!byte_count(e.shape, element_bytes, expected) || expected != e.end - e.begin)
    return bad(fmt::format("shape {} of {} needs {} bytes, but data_offsets {} hold {}", shape_str(e.shape), e.dtype,
                           byte_count(e.shape, element_bytes, expected) ? std::to_string(expected) : "too many",
                           offsets_str(e.begin, e.end), e.end - e.begin));
  return e;
}

// Removes the temporary file unless the write completed and renamed it.

}  // namespace

size_t safetensors_dtype_size(const std::string& dtype) {
  const DTypeInfo* d = find_dtype(dtype);
  return d ? d->bytes : 0;
}

SafeTensor SafeTensor::from_f32(const Shape& shape, const std::vector<float>& values) {
  if (int64_t(values.size()) != numel(shape))
    fail("safetensors: {} values for shape {}", values.size(), shape_str(shape));
  SafeTensor t;
  t.dtype = "F32";
  t.shape = shape;
  t.bytes.resize(values.size() * sizeof(float));
  std::copy_n(reinterpret_cast<const uint8_t*>(values.data()), t.bytes.size(), t.bytes.begin());
  return t;
}

std::vector<float> SafeTensor::to_f32() const {
  const DTypeInfo* d = find_dtype(dtype);
  if (!d) fail("safetensors: cannot convert dtype '{}' to float", dtype);
  if (bytes.size() % d->bytes != 0)
    fail("safetensors: {} bytes are not a whole number of {} elements", bytes.size(), dtype);
  std::vector<float> out(bytes.size() / d->bytes);
  if (dtype == "F32") {  // as stored: one copy rather than a call per element
    std::copy(bytes.begin(), bytes.end(), reinterpret_cast<uint8_t*>(out.data()));
    return out;
  }
  for (size_t i = 0; i < out.size(); ++i) out[i] = d->to_f32(bytes.data() + i * d->bytes);
  return out;
}

SafeTensorsFile SafeTensorsFile::read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail("safetensors file '{}': cannot open it: {}", path, std::strerror(errno));
  std::error_code ec;
  const uint64_t file_bytes = std::filesystem::file_size(path, ec);
  if (ec) fail("safetensors file '{}': cannot read its size: {}", path, ec.message());
  if (file_bytes < 8)
    fail("safetensors file '{}': truncated: {} bytes, fewer than the 8-byte header length", path, file_bytes);
  uint8_t length[8];
  in.read(reinterpret_cast<char*>(length), 8);
  const uint64_t header_bytes = load<uint64_t>(length);
  if (header_bytes > file_bytes - 8)
    fail("safetensors file '{}': truncated: header length {} runs beyond the file ({} bytes after the length)", path,
         header_bytes, file_bytes - 8);
  if (header_bytes > kMaxHeaderBytes)
    fail("safetensors file '{}': header length {} exceeds the format's limit of {} bytes", path, header_bytes,
         kMaxHeaderBytes);
  std::string header(header_bytes, '\0');
  in.read(header.data(), std::streamsize(header_bytes));
  if (!in) fail("safetensors file '{}': reading the {}-byte header failed", path, header_bytes);

  json j;
  try {
    j = json::parse(header);
  } catch (const json::exception& e) {  // parse errors, and numbers beyond double (out_of_range)
    fail("safetensors file '{}': header is not valid JSON: {}", path, e.what());
  }
  if (!j.is_object()) fail("safetensors file '{}': header is not a JSON object", path);

  const uint64_t data_bytes = file_bytes - 8 - header_bytes;
  SafeTensorsFile file;
  file.source = path;
  std::vector<HeaderEntry> entries;
  for (const auto& [name, value] : j.items()) {
    if (name != "__metadata__") {
      entries.push_back(parse_entry(path, name, value, data_bytes));
      continue;
    }
    if (!value.is_object()) fail("safetensors file '{}': \"__metadata__\" is not a JSON object", path);
    for (const auto& [key, text] : value.items()) {
      if (!text.is_string()) fail("safetensors file '{}': metadata '{}' is not a string: {}", path, key, text.dump());
      file.metadata[key] = text.get<std::string>();
    }
  }

  // Empty tensors share no bytes with anyone; gaps between ranges are tolerated (only the ranges are read).
  std::vector<const HeaderEntry*> by_offset;
  for (const HeaderEntry& e : entries)
    if (e.end > e.begin) by_offset.push_back(&e);
  std::sort(by_offset.begin(), by_offset.end(), [](const HeaderEntry* a, const HeaderEntry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  for (size_t i = 1; i < by_offset.size(); ++i) {
    const HeaderEntry &a = *by_offset[i - 1], &b = *by_offset[i];
    if (b.begin < a.end)
      fail("safetensors file '{}': tensors '{}' {} and '{}' {} overlap", path, a.name, offsets_str(a.begin, a.end),
           b.name, offsets_str(b.begin, b.end));
  }

  for (const HeaderEntry& e : entries) {
    SafeTensor& t = file.tensors[e.name];
    t.dtype = e.dtype;
    t.shape = e.shape;
    t.bytes.resize(e.end - e.begin);
    in.seekg(std::streamoff(8 + header_bytes + e.begin));
    in.read(reinterpret_cast<char*>(t.bytes.data()), std::streamsize(t.bytes.size()));
    if (!in) fail("safetensors file '{}': reading tensor '{}' failed", path, e.name);
  }
  return file;
}

void SafeTensorsFile::write(const std::string& path) const {
  // Largest elements first, as the reference writer orders them: with the header padded to 8 bytes every
  // tensor then starts at a multiple of its element size, so readers may map the data in place.
  std::vector<const std::pair<const std::string, SafeTensor>*> order;
  for (const auto& item : tensors) order.push_back(&item);
  std::stable_sort(order.begin(), order.end(), [](const auto* a, const auto* b) {
    return safetensors_dtype_size(a->second.dtype) > safetensors_dtype_size(b->second.dtype);
  });

  json header = json::object();
  uint64_t offset = 0;
  for (const auto* item : order) {
    const auto& [name, t] = *item;
    if (name == "__metadata__") fail("safetensors file '{}': '__metadata__' cannot name a tensor", path);
    const size_t element_bytes = safetensors_dtype_size(t.dtype);
    if (element_bytes == 0) fail("safetensors file '{}': tensor '{}' has unknown dtype '{}'", path, name, t.dtype);
    uint64_t expected = 0;
    if (!byte_count(t.shape, element_bytes, expected) || expected != t.bytes.size())
      fail("safetensors file '{}': tensor '{}' holds {} bytes, but shape {} of {} needs {}", path, name, t.bytes.size(),
           shape_str(t.shape), t.dtype, expected);
    header[name] = {{"dtype", t.dtype}, {"shape", t.shape}, {"data_offsets", {offset, offset + t.bytes.size()}}};
    offset += t.bytes.size();
  }
  if (!metadata.empty()) header["__metadata__"] = metadata;
  std::string text;
  try {
    text = header.dump();
  } catch (const json::exception& e) {  // names and metadata must be valid UTF-8
    fail("safetensors file '{}': cannot encode the header: {}", path, e.what());
  }
  text.append((text.size() + 7) / 8 * 8 - text.size(), ' ');  // the spec allows trailing spaces

  // Checkpoints and weights: on disk before the rename, so a crash leaves the old file or the whole new one.
  try {
    AtomicFile file(path, true);
    const uint64_t length = text.size();
    file.write(&length, 8);
    file.write(text.data(), text.size());
    for (const auto* item : order) file.write(item->second.bytes.data(), item->second.bytes.size());
    file.commit();
  } catch (const Error& e) {
    fail("safetensors file '{}': {}", path, e.what());
  }
}

}  // namespace vkp
