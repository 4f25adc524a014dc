// Procedural images (see synth_textures.h).
#include "data/synth_textures.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace vkp::synth {

namespace {

using Rgb = std::array<double, 3>;

Rgb color(Rng& rng) { return {rng.uniform(), rng.uniform(), rng.uniform()}; }

// Value noise on a `cells` x `cells` lattice that wraps around (so textures tile), smoothstep-interpolated.
struct ValueNoise {
  int cells;
  std::vector<double> values;
  ValueNoise(int cells_, Rng& rng) : cells(cells_), values(size_t(cells_) * size_t(cells_)) {
    for (double& v : values) v = rng.uniform();
  }
  double at(double u, double v) const {  // u, v in [0, 1)
    const double x = u * cells, y = v * cells;
    const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
    const double fx = x - x0, fy = y - y0, sx = fx * fx * (3 - 2 * fx), sy = fy * fy * (3 - 2 * fy);
    auto value = [&](int i, int j) {
      return values[size_t(((j % cells) + cells) % cells) * size_t(cells) + size_t(((i % cells) + cells) % cells)];
    };
    const double top = value(x0, y0) + sx * (value(x0 + 1, y0) - value(x0, y0));
    const double bottom = value(x0, y0 + 1) + sx * (value(x0 + 1, y0 + 1) - value(x0, y0 + 1));
    return top + sy * (bottom - top);
  }
};

double fractal(const std::vector<ValueNoise>& octaves, double u, double v) {
  double sum = 0, weight = 0, w = 1;
  for (const ValueNoise& n : octaves) sum += w * n.at(u, v), weight += w, w *= 0.5;
  return sum / weight;
}

std::vector<ValueNoise> octaves(int first_cells, int count, Rng& rng) {
  std::vector<ValueNoise> o;
  for (int k = 0; k < count; ++k) o.emplace_back(first_cells << k, rng);
  return o;
}

uint8_t byte(double v) { return uint8_t(std::clamp(v, 0.0, 1.0) * 255.0 + 0.5); }

uint32_t pack(const Rgb& c) {
  return uint32_t(byte(c[0])) | uint32_t(byte(c[1])) << 8 | uint32_t(byte(c[2])) << 16 | 0xff000000u;
}

}  // namespace

Texture to_texture(const data::ImageU8& rgb) {
  Texture t;
  t.width = rgb.width;
  t.height = rgb.height;
  t.rgba.resize(size_t(rgb.width) * size_t(rgb.height));
  for (int y = 0; y < rgb.height; ++y)
    for (int x = 0; x < rgb.width; ++x)
      t.rgba[size_t(y) * size_t(rgb.width) + size_t(x)] =
          pack({rgb.at(x, y, 0) / 255.0, rgb.at(x, y, 1) / 255.0, rgb.at(x, y, 2) / 255.0});
  return t;
}

data::ImageU8 background_image(int width, int height, Rng& rng) {
  const int colours = 2 + int(rng.below(3));
  std::vector<Rgb> palette;
  for (int i = 0; i < colours; ++i) palette.push_back(color(rng));
  const auto noise = octaves(2 + int(rng.below(6)), 4, rng);
  const int pattern = int(rng.below(3));  // 0 plain noise, 1 stripes, 2 blobs
  const double stripe_freq = rng.uniform(4, 20), stripe_angle = rng.uniform(0, 3.14159);
  struct Blob {
    double x, y, r;
    Rgb c;
  };
  std::vector<Blob> blobs;
  if (pattern == 2)
    for (int i = 0; i < 12; ++i) blobs.push_back({rng.uniform(), rng.uniform(), rng.uniform(0.02, 0.12), color(rng)});
  data::ImageU8 image(width, height, 3);
  const double aspect = double(width) / double(height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const double u = (x + 0.5) / width, v = (y + 0.5) / height;
      const double n = fractal(noise, u, v) * (colours - 1);
      const int i = std::min(int(n), colours - 2);
      const double f = n - i;
      Rgb c;
      for (int k = 0; k < 3; ++k)
        c[size_t(k)] = palette[size_t(i)][size_t(k)] * (1 - f) + palette[size_t(i + 1)][size_t(k)] * f;
      if (pattern == 1) {
        const double s =
            std::sin((u * aspect * std::cos(stripe_angle) + v * std::sin(stripe_angle)) * stripe_freq * 6.28318);
        for (double& ch : c) ch *= s > 0 ? 1.0 : 0.6;
      }
      for (const Blob& b : blobs)
        if (std::hypot((u - b.x) * aspect, v - b.y) < b.r) c = b.c;
      for (int k = 0; k < 3; ++k) image.at(x, y, k) = byte(c[size_t(k)]);
    }
  return image;
}

Texture facade_texture(int size, Rng& rng) {
  const Rgb wall = {rng.uniform(0.45, 0.85), rng.uniform(0.4, 0.75), rng.uniform(0.3, 0.65)};
  const Rgb glass = {rng.uniform(0.1, 0.3), rng.uniform(0.15, 0.35), rng.uniform(0.25, 0.5)};
  const Rgb frame = {0.9, 0.9, 0.88};
  const auto noise = octaves(8, 3, rng);
  Texture t;
  t.width = t.height = size;
  t.rgba.resize(size_t(size) * size_t(size));
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      // Two windows per direction per tile: each half-tile has a window in its middle 50% x 60%.
      const double u = std::fmod((x + 0.5) / size * 2, 1.0), v = std::fmod((y + 0.5) / size * 2, 1.0);
      const bool in_frame = u > 0.22 && u < 0.78 && v > 0.17 && v < 0.83;
      const bool in_glass = u > 0.26 && u < 0.74 && v > 0.21 && v < 0.79;
      const double n = 0.85 + 0.3 * fractal(noise, (x + 0.5) / size, (y + 0.5) / size);
      Rgb c = in_glass ? glass : in_frame ? frame : wall;
      if (in_glass && u > 0.48 && u < 0.52) c = frame;  // the window's mullion
      for (double& ch : c) ch *= n;
      t.rgba[size_t(y) * size_t(size) + size_t(x)] = pack(c);
    }
  return t;
}

Texture ground_texture(int size, Rng& rng) {
  const Rgb a = {rng.uniform(0.3, 0.5), rng.uniform(0.3, 0.5), rng.uniform(0.25, 0.4)};
  const Rgb b = {rng.uniform(0.5, 0.7), rng.uniform(0.5, 0.65), rng.uniform(0.4, 0.55)};
  const auto noise = octaves(4, 5, rng);
  Texture t;
  t.width = t.height = size;
  t.rgba.resize(size_t(size) * size_t(size));
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double n = fractal(noise, (x + 0.5) / size, (y + 0.5) / size);
      // Paving joints every quarter tile.
      const bool joint = (x % (size / 4)) < 2 || (y % (size / 4)) < 2;
      Rgb c;
      for (int k = 0; k < 3; ++k)
        c[size_t(k)] = (a[size_t(k)] + (b[size_t(k)] - a[size_t(k)]) * n) * (joint ? 0.6 : 1.0);
      t.rgba[size_t(y) * size_t(size) + size_t(x)] = pack(c);
    }
  return t;
}

Texture poster_texture(int width, int height, Rng& rng) {
  std::vector<double> grey(size_t(width) * size_t(height), 0.85);
  const int shapes = 40;
  for (int s = 0; s < shapes; ++s) {
    const int kind = int(rng.below(3));
    const double cx = rng.uniform(0, width), cy = rng.uniform(0, height), r = rng.uniform(0.03, 0.09) * width;
    const double value = rng.uniform() < 0.5 ? rng.uniform(0.02, 0.25) : rng.uniform(0.45, 0.7);
    const double angle = rng.uniform(0, 6.28318);
    for (int y = std::max(0, int(cy - r)); y < std::min(height, int(cy + r) + 1); ++y)
      for (int x = std::max(0, int(cx - r)); x < std::min(width, int(cx + r) + 1); ++x) {
        const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
        const double u = dx * std::cos(angle) + dy * std::sin(angle), v = -dx * std::sin(angle) + dy * std::cos(angle);
        bool inside = false;
        if (kind == 0) inside = u * u + v * v < r * r;
        if (kind == 1) inside = std::abs(u) < r * 0.7 && std::abs(v) < r * 0.45;
        if (kind == 2) inside = v < r * 0.5 && v > -r + 2 * std::abs(u) * 0.9;
        if (inside) grey[size_t(y) * size_t(width) + size_t(x)] = value;
      }
  }
  Texture t;
  t.width = width;
  t.height = height;
  t.rgba.resize(grey.size());
  for (size_t i = 0; i < grey.size(); ++i) t.rgba[i] = pack({grey[i], grey[i], grey[i]});
  return t;
}

}  // namespace vkp::synth
