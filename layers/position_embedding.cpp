#include "layers/position_embedding.h"

#include <cmath>

#include "layers/ops/eltwise.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

namespace {

// sin(p / T^(2 floor(i/2) / n)) for even i, cos for odd i: one channel of an n-channel sinusoid.
double sinusoid(double position, int64_t i, int64_t n, double temperature) {
  double angle = position / std::pow(temperature, double(2 * (i / 2)) / double(n));
  return i % 2 == 0 ? std::sin(angle) : std::cos(angle);
}

void check_positive(const char* what, const char* name, int64_t value) {
  if (value <= 0) fail("{}: {} must be positive, is {}", what, name, value);
}

// x must be [B, L, C] with C = `channels`.
void check_tokens(const char* what, const Tensor& x, int64_t channels) {
  if (!x.valid()) fail("{}: the input is not a valid tensor", what);
  if (x.rank() != 3 || x.dim(2) != channels)
    fail("{}: '{}' has shape {}, expected [B, L, C] with C = {}", what, x.name(), shape_str(x.shape()), channels);
}

}  // namespace

std::vector<float> sine_table_1d(int64_t length, int64_t channels, double temperature) {
  check_positive("sine_position_embedding_1d", "length", length);
  check_positive("sine_position_embedding_1d", "channels", channels);
  if (!(temperature > 0)) fail("sine_position_embedding_1d: temperature {} must be positive", temperature);
  std::vector<float> table(size_t(length * channels));
  for (int64_t pos = 0; pos < length; ++pos)
    for (int64_t c = 0; c < channels; ++c)
      table[size_t(pos * channels + c)] = float(sinusoid(double(pos), c, channels, temperature));
  return table;
}

Tensor sine_position_embedding_1d(Graph& g, int64_t length, int64_t channels, double temperature) {
  return g.constant("sine_position_embedding_1d", {length, channels}, sine_table_1d(length, channels, temperature));
}

std::vector<float> sine_table_2d(int64_t height, int64_t width, int64_t channels, const SinePosition2dOptions& o) {
  const char* op = "sine_position_embedding_2d";
  check_positive(op, "height", height);
  check_positive(op, "width", width);
  check_positive(op, "channels", channels);
  if (channels % 2 != 0) fail("{}: channels {} must be even (half encode y, half x)", op, channels);
  if (!(o.temperature > 0)) fail("{}: temperature {} must be positive", op, o.temperature);
  const int64_t half = channels / 2;
  // DETR's cumulative sum over an all-valid mask: row y has p = y + 1, and the last row holds the extent.
  auto position = [&](int64_t index, int64_t extent) {
    double p = double(index + 1);
    return o.normalize ? (p + o.offset) / (double(extent) + 1e-6) * o.scale : p;
  };
  std::vector<float> table(size_t(height * width * channels));
  for (int64_t y = 0; y < height; ++y)
    for (int64_t x = 0; x < width; ++x)
      for (int64_t c = 0; c < channels; ++c) {
        bool is_y = c < half;
        double p = is_y ? position(y, height) : position(x, width);
        float value = float(sinusoid(p, is_y ? c : c - half, half, o.temperature));
        size_t at = o.channels_first ? size_t((c * height + y) * width + x) : size_t((y * width + x) * channels + c);
        table[at] = value;
      }
  return table;
}

Tensor sine_position_embedding_2d(Graph& g, int64_t height, int64_t width, int64_t channels,
                                  const SinePosition2dOptions& o) {
  Shape shape = o.channels_first ? Shape{channels, height, width} : Shape{height * width, channels};
  return g.constant("sine_position_embedding_2d", shape, sine_table_2d(height, width, channels, o));
}

std::vector<float> sine_box_embedding(const std::vector<float>& boxes, int64_t feats, double temperature) {
  check_positive("sine_box_embedding", "feats", feats);
  if (boxes.size() % 4 != 0) fail("sine_box_embedding: {} numbers are not whole boxes of 4", boxes.size());
  constexpr double kTwoPi = 6.283185307179586;
  std::vector<float> out(boxes.size() * size_t(feats));
  for (size_t b = 0; b < boxes.size(); ++b)
    for (int64_t i = 0; i < feats; ++i)
      out[b * size_t(feats) + size_t(i)] = float(sinusoid(kTwoPi * boxes[b], i, feats, temperature));
  return out;
}

LearnedPositionEmbedding::LearnedPositionEmbedding(Graph& g, const std::string& name, int64_t max_length,
                                                   int64_t channels) {
  check_positive("LearnedPositionEmbedding", "max_length", max_length);
  check_positive("LearnedPositionEmbedding", "channels", channels);
  weight = g.parameter(name, {max_length, channels}, Init::normal(0.0, 0.02));
}

Tensor LearnedPositionEmbedding::table(int64_t length) const {
  if (length <= 0 || length > weight.dim(0))
    fail("LearnedPositionEmbedding '{}': {} positions requested, the table holds {}", weight.name(), length,
         weight.dim(0));
  return slice(weight, 0, 0, length);
}

Tensor LearnedPositionEmbedding::operator()(Tensor x) const {
  check_tokens("LearnedPositionEmbedding", x, weight.dim(1));
  return add(x, table(x.dim(1)));
}

LearnedPositionEmbedding2d::LearnedPositionEmbedding2d(Graph& g, const std::string& name, int64_t max_extent,
                                                       int64_t channels) {
  check_positive("LearnedPositionEmbedding2d", "max_extent", max_extent);
  if (channels <= 0 || channels % 2 != 0)
    fail("LearnedPositionEmbedding2d '{}': channels {} must be positive and even", name, channels);
  row_embed = g.parameter(name + ".row_embed", {max_extent, channels / 2}, Init::uniform(0.0, 1.0));
  col_embed = g.parameter(name + ".col_embed", {max_extent, channels / 2}, Init::uniform(0.0, 1.0));
}

Tensor LearnedPositionEmbedding2d::operator()(int64_t height, int64_t width) const {
  int64_t max_extent = row_embed.dim(0), half = row_embed.dim(1);
  if (height <= 0 || width <= 0 || height > max_extent || width > max_extent)
    fail("LearnedPositionEmbedding2d '{}': a {} x {} map exceeds the {} rows and columns of the tables",
         row_embed.name(), height, width, max_extent);
  Tensor cols = expand(reshape(slice(col_embed, 0, 0, width), {1, width, half}), {height, width, half});
  Tensor rows = expand(reshape(slice(row_embed, 0, 0, height), {height, 1, half}), {height, width, half});
  return reshape(concat({cols, rows}, 2), {height * width, 2 * half});
}

ClsToken::ClsToken(Graph& g, const std::string& name, int64_t channels) {
  check_positive("ClsToken", "channels", channels);
  token = g.parameter(name, {1, 1, channels}, Init::normal(0.0, 0.02));
}

Tensor ClsToken::operator()(Tensor x) const {
  check_tokens("ClsToken", x, token.dim(2));
  return concat({expand(token, {x.dim(0), 1, token.dim(2)}), x}, 1);
}

}  // namespace vkp
