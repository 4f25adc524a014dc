#pragma once
// A JSON file parsed together with the line of every key and container down to a few levels, so the dataset
// readers can say "<file>:<line>: at /0/1/cam_t_m2c: 2 numbers, expected 3". Internal to data/*.cpp (it pulls in
// nlohmann/json.hpp, which stays out of the public headers).
#include <nlohmann/json.hpp>
#include <string>
#include <unordered_map>
#include <vector>

namespace vkp::data {

class JsonDoc {
 public:
  using json = nlohmann::json;
  // Syntax errors (NaN is not JSON) name the file and line; a missing file names the file.
  static JsonDoc read(const std::string& path);

  const json& root() const { return root_; }
  const std::string& path() const { return path_; }
  // The line of the value at `pointer` ("/0/1/cam_t_m2c"), or of its nearest ancestor that was recorded.
  size_t line(const std::string& pointer) const;
  [[noreturn]] void fail(const std::string& pointer, const std::string& message) const;

  // Typed access to `object[key]` where `object` sits at `pointer`; errors name file, line and key.
  const json& member(const json& object, const std::string& pointer, const std::string& key) const;
  const json* optional_member(const json& object, const std::string& pointer, const std::string& key) const;
  double number(const json& object, const std::string& pointer, const std::string& key) const;
  int64_t integer(const json& object, const std::string& pointer, const std::string& key) const;
  // A non-negative integer that fits an int (an id, a pixel count): larger values are errors, not wrapped.
  int natural(const json& object, const std::string& pointer, const std::string& key) const;
  std::vector<double> numbers(const json& object, const std::string& pointer, const std::string& key,
                              size_t count) const;
  std::vector<double> numbers_of(const json& array, const std::string& pointer, size_t count) const;
  const json& object_at(const json& value, const std::string& pointer) const;  // fails unless an object
  const json& array_at(const json& value, const std::string& pointer) const;   // fails unless an array
  // A top-level key such as "12" (image or object id) as an integer.
  int id_key(const std::string& key, const std::string& what) const;

 private:
  friend struct LineTrackingSax;
  std::string path_;
  json root_;
  std::unordered_map<std::string, size_t> lines_;
};

// Writes a top-level object one key per line, values compact, as the BOP toolkit does: a diff shows which image
// changed and a reader's line numbers point at the image. `entries` are (key, value) in the order given.
void write_json_lines(const std::string& path, const std::vector<std::pair<std::string, nlohmann::json>>& entries);

// A finite double as JSON; NaN or infinity fails naming `what` (nlohmann would silently write null).
nlohmann::json finite_json(double v, const std::string& what);

}  // namespace vkp::data
