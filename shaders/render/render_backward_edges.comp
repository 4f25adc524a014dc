#version 450
#extension GL_GOOGLE_include_directive : require
// The render node's gradient at the pixels render/edge_list.comp listed (those with a neighbour showing another
// triangle), a few workgroups per image walking the list: the colour's gradient moved between the pixels of each
// blended pair as the forward moved the values (into g_rgb_moved, which render/render_backward.comp reads at these
// pixels), and the contributions of the two pairs each pixel owns (right, down) through their crossing.
#define MOVED_GRADIENT_WRITER
#include "render_backward.glsl"

void main() {
  uint hw = pc.width * pc.height;
  uint image = gl_WorkGroupID.y;
  load_first_item(image);
  uint count = counters[4 * image + 3];
  uint stride = gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  uint i = gl_GlobalInvocationID.x;
  do {  // do-while: lavapipe runs a for loop's body once more than needed
    bool live = i < count;
    uint x = live ? list[image * hw + i] : 0u;
    uvec2 rc = row_column(x);
    uint row = rc.x, column = rc.y;
    vec2 here = vec2(int(column) - pc.origin_x, int(row) - pc.origin_y);
    uint id = keys[image * hw + x].x;
    // The four pairs (left, right, up, down): the colour's gradient as the antialiasing moved it, and the two this
    // pixel owns (right, down).
    vec3 g_colour = HAS_GRGB ? colour_grad(image, hw, x) : vec3(0.0);
    vec3 g_own = g_colour;
    PairEdge owned[2];
    uint owned_ids[2];
    owned[0].found = false;
    owned[1].found = false;
    owned_ids[0] = EMPTY_ID;
    owned_ids[1] = EMPTY_ID;
    for (uint d = 0u; d < 4u; ++d) {
      Neighbour n = neighbour(image, hw, x, row, column, here, id, d);
      if (d == 1u || d == 3u) {  // the pairs this pixel owns
        owned[d == 1u ? 0 : 1] = n.e;
        owned_ids[d == 1u ? 0 : 1] = n.inside ? n.id : EMPTY_ID;
      }
      if (!HAS_GRGB || !n.e.found) continue;
      // out_moved = c_moved + w (c_other - c_moved): c_moved keeps 1 - w of the moved pixel's gradient, c_other gets w.
      if (n.this_moves) g_colour -= n.w * g_own;
      else g_colour += n.w * colour_grad(image, hw, n.y);
    }
    if (live && HAS_GRGB) {
      uint plane = image * 3u * hw + x;
      g_rgb_moved[plane] = g_colour.x;
      g_rgb_moved[plane + hw] = g_colour.y;
      g_rgb_moved[plane + 2u * hw] = g_colour.z;
    }
    if (live) {
      if (column + 1u < pc.width)
        pair_backward(image, hw, 1u, x, x + 1u, id, owned_ids[0], here, here + vec2(1.0, 0.0), owned[0]);
      else
        store(image, hw, 1u, x, -1, zero_partials());
      if (row + 1u < pc.height)
        pair_backward(image, hw, 2u, x, x + pc.width, id, owned_ids[1], here, here + vec2(0.0, 1.0), owned[1]);
      else
        store(image, hw, 2u, x, -1, zero_partials());
    }
    i += stride;
  } while (i < count);
  write_group_sum(image, 1u);
}
