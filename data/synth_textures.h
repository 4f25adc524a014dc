#pragma once
// Procedural images for the synthetic datasets: random backgrounds, facades, ground and a "shapes" poster, all
// deterministic by their Rng.
#include <cstddef>

#include "data/image.h"
#include "render/mesh.h"
#include "runtime/random.h"

namespace vkp::synth {

// Multi-octave value noise blending 2-4 random colours, with random stripes or blobs on top: a cluttered
// background for BOP scenes (RGB).
data::ImageU8 background_image(int width, int height, Rng& rng);
// A building facade tile (wall, a 2 x 2 grid of windows with frames), seamless when repeated.
Texture facade_texture(int size, Rng& rng);
// Paving / grass-like noise, seamless when repeated.
Texture ground_texture(int size, Rng& rng);
// High-contrast random discs, rectangles and triangles on a light background (the Event Camera Dataset's
// "shapes" and "poster" sequences).
Texture poster_texture(int width, int height, Rng& rng);

Texture to_texture(const data::ImageU8& rgb);

}  // namespace vkp::synth
