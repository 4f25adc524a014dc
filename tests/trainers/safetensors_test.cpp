// The safetensors reader and writer: round trips, a file written byte by byte, every malformed-file error,
// atomic replacement.
#include "trainers/io/safetensors.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "runtime/error.h"
#include "test_support.h"

namespace vkp {
namespace {

namespace fs = std::filesystem;

class SafeTensorsTest : public test::TempDirTest {
 protected:
  std::vector<std::string> files() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
};

template <typename T>
std::vector<uint8_t> bytes_of(const std::vector<T>& values) {
  std::vector<uint8_t> b(values.size() * sizeof(T));
  std::copy_n(reinterpret_cast<const uint8_t*>(values.data()), b.size(), b.begin());
  return b;
}

SafeTensor tensor(const std::string& dtype, const Shape& shape, std::vector<uint8_t> bytes) {
  return SafeTensor{dtype, shape, std::move(bytes)};
}

// The on-disk layout spelled out: the 8-byte little-endian length, the header, the data.
std::string file_bytes(const std::string& header, const std::string& data, uint64_t length) {
  std::string out;
  for (int i = 0; i < 8; ++i) out += char((length >> (8 * i)) & 0xff);
  return out + header + data;
}
std::string file_bytes(const std::string& header, const std::string& data) {
  return file_bytes(header, data, header.size());
}

void write_raw(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

std::string read_raw(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string floats(std::initializer_list<float> values) {
  std::string s(values.size() * 4, '\0');
  std::memcpy(s.data(), values.begin(), s.size());
  return s;
}

void expect_same(const SafeTensorsFile& a, const SafeTensorsFile& b) {
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (const auto& [name, t] : a.tensors) {
    auto it = b.tensors.find(name);
    ASSERT_NE(it, b.tensors.end()) << name;
    EXPECT_EQ(it->second.dtype, t.dtype) << name;
    EXPECT_EQ(it->second.shape, t.shape) << name;
    EXPECT_EQ(it->second.bytes, t.bytes) << name;
  }
  EXPECT_EQ(a.metadata, b.metadata);
}

TEST_F(SafeTensorsTest, RoundTripOfSeveralDtypesAndShapes) {
  SafeTensorsFile f;
  f.tensors["weights"] = SafeTensor::from_f32({2, 3}, {1, -2, 3.5f, 0, 1e-30f, -7});
  f.tensors["half"] = tensor("F16", {4}, bytes_of<uint16_t>({0x3c00, 0xc000, 0x3800, 0x7bff}));
  f.tensors["brain"] = tensor("BF16", {2}, bytes_of<uint16_t>({0x3f80, 0xc040}));
  f.tensors["counts"] = tensor("I64", {3}, bytes_of<int64_t>({-1, 0, int64_t(1) << 40}));
  f.tensors["scalar"] = tensor("I32", {}, bytes_of<int32_t>({-42}));
  f.tensors["mask"] = tensor("U8", {5}, {0, 1, 2, 254, 255});
  f.tensors["double"] = tensor("F64", {1, 2}, bytes_of<double>({0.1, -1e10}));
  f.tensors["empty"] = tensor("F32", {0, 3}, {});
  f.metadata = {{"format", "pt"}, {"note", "ünïcode and \"quotes\""}};
  f.write(path("a.safetensors"));
  SafeTensorsFile back = SafeTensorsFile::read(path("a.safetensors"));
  expect_same(f, back);
  EXPECT_EQ(back.source, path("a.safetensors"));

  EXPECT_EQ(back.tensors["half"].to_f32(), (std::vector<float>{1, -2, 0.5f, 65504}));
  EXPECT_EQ(back.tensors["brain"].to_f32(), (std::vector<float>{1, -3}));
  EXPECT_EQ(back.tensors["counts"].to_f32(), (std::vector<float>{-1, 0, 1099511627776.0f}));
  EXPECT_EQ(back.tensors["scalar"].to_f32(), (std::vector<float>{-42}));
  EXPECT_EQ(back.tensors["mask"].to_f32(), (std::vector<float>{0, 1, 2, 254, 255}));
  EXPECT_EQ(back.tensors["double"].to_f32(), (std::vector<float>{0.1f, -1e10f}));
  EXPECT_TRUE(back.tensors["empty"].to_f32().empty());

  // The header length is a multiple of 8, so every tensor (largest elements first) is aligned to its size.
  std::string raw = read_raw(path("a.safetensors"));
  uint64_t header_bytes = 0;
  std::memcpy(&header_bytes, raw.data(), 8);
  EXPECT_EQ(header_bytes % 8, 0u);
  EXPECT_EQ(raw[8], '{');
}

TEST_F(SafeTensorsTest, NoTensorsAndEmptyMetadata) {
  SafeTensorsFile f;
  f.write(path("empty.safetensors"));
  // "{}" padded with spaces to 8 bytes; no "__metadata__" when there is none.
  EXPECT_EQ(read_raw(path("empty.safetensors")), file_bytes("{}      ", ""));
  SafeTensorsFile back = SafeTensorsFile::read(path("empty.safetensors"));
  EXPECT_TRUE(back.tensors.empty());
  EXPECT_TRUE(back.metadata.empty());
}

TEST_F(SafeTensorsTest, ManyTensors) {
  SafeTensorsFile f;
  const char* dtypes[] = {"F32", "F16", "I64", "U8", "BF16", "I32", "F64", "I8"};
  for (int i = 0; i < 300; ++i) {
    const std::string dtype = dtypes[i % 8];
    const Shape shape = {i % 5, 1 + i % 3};
    std::vector<uint8_t> bytes(size_t(numel(shape)) * safetensors_dtype_size(dtype));
    for (size_t k = 0; k < bytes.size(); ++k) bytes[k] = uint8_t(i * 31 + int(k));
    f.tensors[fmt::format("layer{}.w", i)] = tensor(dtype, shape, std::move(bytes));
  }
  f.write(path("many.safetensors"));
  expect_same(f, SafeTensorsFile::read(path("many.safetensors")));
}

// Bytes as another writer (Python's safetensors) lays them out: keys in any order, no padding.
TEST_F(SafeTensorsTest, ReadsAFileWrittenByteByByte) {
  const std::string header = R"({"__metadata__":{"format":"pt"},"b":{"dtype":"I32","shape":[2],"data_offsets":[8,16]},)"
                             R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  std::string data = floats({1.5f, -2.0f});
  const int32_t ints[] = {7, -9};
  data.append(reinterpret_cast<const char*>(ints), 8);
  write_raw(path("hand.safetensors"), file_bytes(header, data));

  SafeTensorsFile f = SafeTensorsFile::read(path("hand.safetensors"));
  ASSERT_EQ(f.tensors.size(), 2u);
  EXPECT_EQ(f.tensors["a"].dtype, "F32");
  EXPECT_EQ(f.tensors["a"].shape, (Shape{2}));
  EXPECT_EQ(f.tensors["a"].to_f32(), (std::vector<float>{1.5f, -2.0f}));
  EXPECT_EQ(f.tensors["b"].dtype, "I32");
  EXPECT_EQ(f.tensors["b"].to_f32(), (std::vector<float>{7, -9}));
  EXPECT_EQ(f.metadata, (std::map<std::string, std::string>{{"format", "pt"}}));
}

// The writer's bytes pinned down: compact JSON, keys sorted, spaces to a multiple of 8, then the data.
TEST_F(SafeTensorsTest, WritesTheExpectedBytes) {
  SafeTensorsFile f;
  f.tensors["x"] = SafeTensor::from_f32({2}, {1.0f, 2.0f});
  f.metadata["k"] = "v";
  f.write(path("x.safetensors"));
  std::string header = R"({"__metadata__":{"k":"v"},"x":{"data_offsets":[0,8],"dtype":"F32","shape":[2]}})";
  header.append((header.size() + 7) / 8 * 8 - header.size(), ' ');
  EXPECT_EQ(read_raw(path("x.safetensors")), file_bytes(header, floats({1.0f, 2.0f})));
}

TEST_F(SafeTensorsTest, ConvertsEveryNumericDtypeToFloat) {
  auto f32 = [](const std::string& dtype, std::vector<uint8_t> bytes) {
    return tensor(dtype, {int64_t(bytes.size() / safetensors_dtype_size(dtype))}, std::move(bytes)).to_f32();
  };
  // F16: smallest subnormal, negative zero, infinity, NaN.
  std::vector<float> half = f32("F16", bytes_of<uint16_t>({0x0001, 0x8000, 0x7c00, 0x7e00}));
  EXPECT_EQ(half[0], std::ldexp(1.0f, -24));
  EXPECT_TRUE(half[1] == 0.0f && std::signbit(half[1]));
  EXPECT_EQ(half[2], std::numeric_limits<float>::infinity());
  EXPECT_TRUE(std::isnan(half[3]));
  // F8_E5M2 is F16's top byte; F8_E4M3 (fn): 0x38 = 1.0, 0x7e = 448 (the largest), 0x01 = 2^-9, 0x7f = NaN.
  EXPECT_EQ(f32("F8_E5M2", {0x3c, 0xc0}), (std::vector<float>{1.0f, -2.0f}));
  std::vector<float> e4m3 = f32("F8_E4M3", {0x38, 0x7e, 0x01, 0xb8, 0x7f});
  EXPECT_EQ(e4m3[0], 1.0f);
  EXPECT_EQ(e4m3[1], 448.0f);
  EXPECT_EQ(e4m3[2], std::ldexp(1.0f, -9));
  EXPECT_EQ(e4m3[3], -1.0f);
  EXPECT_TRUE(std::isnan(e4m3[4]));
  EXPECT_EQ(f32("I8", {0xff, 0x7f}), (std::vector<float>{-1, 127}));
  EXPECT_EQ(f32("I16", bytes_of<int16_t>({-300, 300})), (std::vector<float>{-300, 300}));
  EXPECT_EQ(f32("U16", bytes_of<uint16_t>({65535})), (std::vector<float>{65535}));
  EXPECT_EQ(f32("U32", bytes_of<uint32_t>({4000000000u})), (std::vector<float>{4e9f}));
  EXPECT_EQ(f32("U64", bytes_of<uint64_t>({uint64_t(1) << 63})), (std::vector<float>{9.223372036854775808e18f}));
  EXPECT_EQ(f32("BOOL", {0, 1}), (std::vector<float>{0, 1}));
}

struct Malformed {
  const char* label;
  std::string bytes;
  const char* problem;  // expected in the message
};

TEST_F(SafeTensorsTest, EveryMalformedFileIsAnErrorNamingFileAndProblem) {
  const std::string eight = floats({1, 2});
  auto one = [&](const std::string& entry, const std::string& data) {
    return file_bytes(R"({"t":)" + entry + "}", data);
  };
  const std::vector<Malformed> cases = {
      {"truncated", std::string("\x05\x00\x00", 3), "truncated: 3 bytes, fewer than the 8-byte header length"},
      {"length beyond the file", file_bytes("{}", "", 1000), "header length 1000 runs beyond the file (2 bytes"},
      {"bad JSON", file_bytes(R"({"t": {"dtype": )", ""), "header is not valid JSON"},
      // A number past double's range is nlohmann's out_of_range, not a parse_error (found by fuzz.readers).
      {"number overflow", file_bytes(R"({"t": 2E999999})", ""), "header is not valid JSON"},
      {"not an object", file_bytes("[1, 2]", ""), "header is not a JSON object"},
      {"entry not an object", one("3", ""), "tensor 't': its header entry is not a JSON object"},
      {"no dtype", one(R"({"shape":[2],"data_offsets":[0,8]})", eight), "tensor 't': no \"dtype\" string"},
      {"unknown dtype", one(R"({"dtype":"F33","shape":[2],"data_offsets":[0,8]})", eight),
       "tensor 't': unknown dtype 'F33'"},
      {"no shape", one(R"({"dtype":"F32","data_offsets":[0,8]})", eight), "tensor 't': no \"shape\" array"},
      {"negative dim", one(R"({"dtype":"F32","shape":[-2],"data_offsets":[0,8]})", eight),
       "shape [-2] is not a list of non-negative integers"},
      {"no offsets", one(R"({"dtype":"F32","shape":[2],"data_offsets":[0]})", eight),
       "no \"data_offsets\" pair of non-negative integers"},
      {"offsets reversed", one(R"({"dtype":"F32","shape":[0],"data_offsets":[8,0]})", eight),
       "data_offsets [8, 0] end before they begin"},
      {"offsets out of range", one(R"({"dtype":"F32","shape":[4],"data_offsets":[0,16]})", eight),
       "data_offsets [0, 16] run beyond the data section (8 bytes): offsets out of range"},
      {"shape and bytes disagree", one(R"({"dtype":"F32","shape":[3],"data_offsets":[0,8]})", eight),
       "shape [3] of F32 needs 12 bytes, but data_offsets [0, 8] hold 8"},
      {"overlap",
       file_bytes(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                  R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                  floats({1, 2, 3})),
       "tensors 'a' [0, 8] and 'b' [4, 12] overlap"},
      {"metadata not an object", file_bytes(R"({"__metadata__":[1]})", ""), "\"__metadata__\" is not a JSON object"},
      {"metadata value not a string", file_bytes(R"({"__metadata__":{"step":3}})", ""),
       "metadata 'step' is not a string: 3"},
  };
  for (const Malformed& c : cases) {
    const std::string file = path("bad.safetensors");
    write_raw(file, c.bytes);
    try {
      SafeTensorsFile::read(file);
      ADD_FAILURE() << c.label << ": no error";
    } catch (const Error& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find("'" + file + "'"), std::string::npos) << c.label << ": " << message;
      EXPECT_NE(message.find(c.problem), std::string::npos) << c.label << ": " << message;
    }
  }
  try {
    SafeTensorsFile::read(path("absent.safetensors"));
    ADD_FAILURE() << "absent file: no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path("absent.safetensors") + "': cannot open it"), std::string::npos)
        << e.what();
  }
}

TEST_F(SafeTensorsTest, WriteRejectsTensorsThatDisagreeWithTheirShape) {
  SafeTensorsFile f;
  f.tensors["w"] = tensor("F32", {3}, std::vector<uint8_t>(8));
  try {
    f.write(path("w.safetensors"));
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tensor 'w' holds 8 bytes, but shape [3] of F32 needs 12"), std::string::npos)
        << e.what();
  }
  f.tensors["w"] = tensor("Q4", {3}, std::vector<uint8_t>(3));
  EXPECT_THROW(f.write(path("w.safetensors")), Error);
  EXPECT_TRUE(files().empty());
}

TEST_F(SafeTensorsTest, WriteIntoAMissingDirectoryFailsAndLeavesNothing) {
  SafeTensorsFile f;
  f.tensors["x"] = SafeTensor::from_f32({1}, {1});
  const std::string target = path("no/such/dir/x.safetensors");
  try {
    f.write(target);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'" + target + "'"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(path("no")));
  EXPECT_TRUE(files().empty());
}

TEST_F(SafeTensorsTest, AnExistingFileIsReplacedOnlyOnSuccess) {
  SafeTensorsFile first, second, broken;
  first.tensors["x"] = SafeTensor::from_f32({2}, {1, 2});
  second.tensors["y"] = SafeTensor::from_f32({3}, {3, 4, 5});
  broken.tensors["z"] = tensor("F32", {2}, std::vector<uint8_t>(5));
  const std::string target = path("model.safetensors");
  first.write(target);
  const std::string before = read_raw(target);

  EXPECT_THROW(broken.write(target), Error);  // rejected before any byte is written
  EXPECT_EQ(read_raw(target), before);

  // A failure after the temporary file is complete: renaming onto a directory. The temporary goes away.
  fs::create_directory(path("a_directory"));
  EXPECT_THROW(first.write(path("a_directory")), Error);
  EXPECT_EQ(files(), (std::vector<std::string>{"a_directory", "model.safetensors"}));

  second.write(target);
  expect_same(second, SafeTensorsFile::read(target));
  EXPECT_EQ(files(), (std::vector<std::string>{"a_directory", "model.safetensors"}));
}

}  // namespace
}  // namespace vkp
