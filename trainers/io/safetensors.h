#pragma once
// Hugging Face's safetensors format (https://huggingface.co/docs/safetensors): an 8-byte little-endian header
// length N, N bytes of JSON {"<tensor>": {"dtype", "shape", "data_offsets": [begin, end]}, "__metadata__":
// {string: string}}, then the raw little-endian tensor bytes, offsets relative to the end of the header.
// Files written here load in PyTorch (safetensors.torch.load_file) and the other way round.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "runtime/tensor.h"

namespace vkp {

// Bytes per element of a safetensors dtype ("F32", "BF16", "I64", ...); 0 for a dtype this reader does not know.
size_t safetensors_dtype_size(const std::string& dtype);

struct SafeTensor {
  std::string dtype;           // "F32", "F16", "BF16", "F64", "I64", "I32", "I16", "I8", "U8", "BOOL", ...
  Shape shape;                 // [] is a scalar (one element)
  std::vector<uint8_t> bytes;  // little-endian, numel(shape) * safetensors_dtype_size(dtype) of them

  static SafeTensor from_f32(const Shape& shape, const std::vector<float>& values);
  // Every element as a float: floats are rounded to nearest, integers converted (large ones lose precision).
  std::vector<float> to_f32() const;
};

class SafeTensorsFile {
 public:
  // Validates the whole header before reading data; every problem is an Error naming the file and what is wrong.
  static SafeTensorsFile read(const std::string& path);
  // Writes a temporary beside `path` and renames it over `path` (runtime/atomic_file.h): readers never see a
  // partly written file, and an existing file is replaced only when the new one is complete.
  void write(const std::string& path) const;

  std::map<std::string, SafeTensor> tensors;
  std::map<std::string, std::string> metadata;  // "__metadata__"; written only when not empty
  std::string source;                           // the path read() read, for errors about the contents; not written
};

}  // namespace vkp
