#ifndef VKPOSE_RENDER_BACKWARD_GLSL
#define VKPOSE_RENDER_BACKWARD_GLSL
// Shared by the render node's gradient kernels (render/render_backward_edges.comp, then render/render_backward.comp):
// the gradient with respect to each item's pose [R | t] and K' (fx, fy, cx, cy), pixel by pixel, and with
// COLOUR_GRAD the per-vertex colours' (a fixed-point scatter, colour_fixed_point.glsl). Every pixel gets three
// contributions of 16 partials, each with the slot (item in the image) it belongs to; with one item per image
// (REDUCE) lanes and workgroups sum them in a fixed order, else they are stored per pixel and
// render/render_grad_sum.comp sums them per item in a fixed order (deterministic either way, no float atomics):
// 0. the surface seen at the pixel: depth, object coordinates and the shaded colour as functions of the triangle's
//    camera-frame corners X_i = R v_i + t and the pixel's ray r = ((u - cx) / fx, (v - cy) / fy, 1): depth
//    z = n.X_0 / n.r with n = (X_1 - X_0) x (X_2 - X_0), barycentrics w_i = r.(X_j x X_k) / r.n, the object point
//    sum_i w_i v_i, the normal (R times the interpolated or face normal, normalized, turned to the camera), and
//    the colour through the interpolated albedo and normal and the Phong terms of
//    render/resolve.comp (the colour's gradient being the antialiased image's, moved between the pixels of each
//    blended pair as the forward moved the values);
// 1, 2. the antialiased mask's and colour's pairs with the right and the lower neighbour (render/edges.glsl):
//    through the crossing t = E(f) / (E(f) - E(o)) of the edge function of the edge's projected corners.
#define SETUPS_BINDING 1
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;
layout(constant_id = 1) const bool HAS_GMASK = false;
layout(constant_id = 2) const bool HAS_GDEPTH = false;
layout(constant_id = 3) const bool HAS_GXYZ = false;
layout(constant_id = 4) const bool HAS_GRGB = false;
layout(constant_id = 6) const bool HAS_GNORMALS = false;
layout(constant_id = 5) const bool ANTIALIAS = false;  // the forward antialiased mask and colour (else no pairs)
layout(constant_id = 7) const bool COLOR_TENSOR = false;  // the albedo from the Colors binding (MeshTensors::colors)
layout(constant_id = 8) const bool COLOUR_GRAD = false;   // and the gradient with respect to it
layout(constant_id = 9) const bool TEXTURES = false;      // some mesh of the library has a texture
// One item per image: every contribution is the image's item's, so each lane sums its pixels' and each workgroup
// its lanes' (fixed orders), and the Partials binding holds one record per workgroup, [images, PARTS, groups, 16]
// (part 0 render/render_backward.comp's, part 1 render/render_backward_edges.comp's), not one per pixel.
layout(constant_id = 10) const bool REDUCE = false;
layout(constant_id = 11) const uint PARTS = 1;

layout(std430, binding = 0) readonly buffer Keys { uvec2 keys[]; };
layout(std430, binding = 2) readonly buffer Indices { uvec4 indices[]; };
layout(std430, binding = 3) readonly buffer Positions { vec4 positions[]; };
layout(std430, binding = 4) readonly buffer Neighbours { ivec4 neighbours[]; };
layout(std430, binding = 5) readonly buffer Intrinsics { vec4 intrinsics[]; };
layout(std430, binding = 6) readonly buffer Crops { vec4 crops[]; };
layout(std430, binding = 7) readonly buffer Mask { float mask[]; };        // [images, 1, H, W] before antialiasing
layout(std430, binding = 8) readonly buffer GradMask { float g_mask[]; };  // of the antialiased mask
layout(std430, binding = 9) readonly buffer GradDepth { float g_depth[]; };
layout(std430, binding = 10) readonly buffer GradXyz { float g_xyz[]; };   // [images, 3, H, W]
// [images, 3, 16, H, W], or with REDUCE [images, PARTS, groups, 16]
layout(std430, binding = 11) writeonly buffer Partials { float partials[]; };
layout(std430, binding = 12) writeonly buffer Slots { int slots[]; };  // [images, 3, H, W], -1: none (not REDUCE)
layout(std430, binding = 13) readonly buffer Rgb { float rgb[]; };            // [images, 3, H, W] before antialiasing
layout(std430, binding = 14) readonly buffer GradRgb { float g_rgb[]; };      // of the antialiased image
layout(std430, binding = 15) readonly buffer Attributes { vec4 attributes[]; };  // (n, r), (g, b, u, v) per vertex
// The colour's gradient at edge pixels, moved between blended pairs: written by render/render_backward_edges.comp
// (MOVED_GRADIENT_WRITER), read by render/render_backward.comp.
#ifdef MOVED_GRADIENT_WRITER
layout(std430, binding = 16) writeonly buffer GradRgbMoved { float g_rgb_moved[]; };
#else
layout(std430, binding = 16) readonly buffer GradRgbMoved { float g_rgb_moved[]; };
#endif
// [images, H * W]: the edge pixels (render/render_backward_edges.comp) or the covered ones (render_backward.comp)
layout(std430, binding = 17) readonly buffer List { uint list[]; };
layout(std430, binding = 18) readonly buffer Counters { uint counters[]; };  // [images, 4]: words 2, 3 = their counts
layout(std430, binding = 19) readonly buffer GradNormals { float g_normals[]; };  // [images, 3, H, W]
layout(std430, binding = 20) readonly buffer Colors { float colors[]; };  // [library vertices, 3]
// The colour gradient's fixed-point words [vertices, 3, 2] and the largest |dL/d rgb| (colour_fixed_point.glsl).
layout(std430, binding = 21) buffer ColourAccumulator { uint colour_accumulator[]; };
layout(std430, binding = 22) readonly buffer Largest { uint largest[]; };
layout(std430, binding = 23) readonly buffer Texels { uint texels[]; };  // RGBA8 (render/resolve.comp's)
#define COLOUR_ACCUMULATOR colour_accumulator
#include "colour_fixed_point.glsl"

vec3 vertex_color(uint v) { return vec3(colors[3u * v], colors[3u * v + 1u], colors[3u * v + 2u]); }
#include "edges.glsl"
#include "texture.glsl"

// 16 partials: [R | t] row-major (12), then K' (fx, fy, cx, cy).
struct Partials16 {
  mat3 r;  // r[c][row] = d/dR[row][c] (GLSL matrices are column-major)
  vec3 t;
  vec4 k;
};

void add_corner(inout Partials16 g, vec3 g_x, vec3 v) {
  g.r[0] += g_x * v.x;
  g.r[1] += g_x * v.y;
  g.r[2] += g_x * v.z;
  g.t += g_x;
}

// Gradient of a screen position u = (fx x / z + cx, fy y / z + cy) into the camera point and K'.
vec3 screen_backward(vec2 g_u, vec3 x, vec4 k, inout vec4 g_k) {
  float iz = 1.0 / x.z;
  g_k += vec4(g_u.x * x.x * iz, g_u.y * x.y * iz, g_u.x, g_u.y);
  return vec3(g_u.x * k.x * iz, g_u.y * k.y * iz, -(g_u.x * k.x * x.x + g_u.y * k.y * x.y) * iz * iz);
}

Partials16 zero_partials() {
  Partials16 g;
  g.r = mat3(0.0);
  g.t = vec3(0.0);
  g.k = vec4(0.0);
  return g;
}

Partials16 lane_sum = Partials16(mat3(0.0), vec3(0.0), vec4(0.0));  // REDUCE: this lane's contributions so far

void store(uint image, uint hw, uint kind, uint p, int slot, Partials16 g) {
  if (REDUCE) {
    if (slot >= 0) {
      lane_sum.r += g.r;
      lane_sum.t += g.t;
      lane_sum.k += g.k;
    }
    return;
  }
  uint base = (image * 3u + kind) * 16u * hw + p;
  for (uint row = 0u; row < 3u; ++row) {
    for (uint c = 0u; c < 3u; ++c) partials[base + (4u * row + c) * hw] = g.r[c][row];
    partials[base + (4u * row + 3u) * hw] = g.t[row];
  }
  for (uint j = 0u; j < 4u; ++j) partials[base + (12u + j) * hw] = g.k[j];
  slots[(image * 3u + kind) * hw + p] = slot;
}

shared float group_sums[16][64];

// REDUCE: the workgroup's sum of its lanes' (a fixed tree), written as its record of part `part`. Call it where
// every lane of the workgroup arrives (after the pixel loop).
void write_group_sum(uint image, uint part) {
  if (!REDUCE) return;
  uint lane = gl_LocalInvocationID.x;
  for (uint row = 0u; row < 3u; ++row) {
    for (uint c = 0u; c < 3u; ++c) group_sums[4u * row + c][lane] = lane_sum.r[c][row];
    group_sums[4u * row + 3u][lane] = lane_sum.t[row];
  }
  for (uint j = 0u; j < 4u; ++j) group_sums[12u + j][lane] = lane_sum.k[j];
  barrier();
  for (uint half_size = 32u; half_size > 0u; half_size >>= 1u) {
    if (lane < half_size)
      for (uint j = 0u; j < 16u; ++j) group_sums[j][lane] += group_sums[j][lane + half_size];
    barrier();
  }
  if (lane < 16u)
    partials[((image * PARTS + part) * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 16u + lane] = group_sums[lane][0];
}

vec3 colour(uint image, uint hw, uint p) {
  uint plane = image * 3u * hw + p;
  return vec3(rgb[plane], rgb[plane + hw], rgb[plane + 2u * hw]);
}

vec3 colour_grad(uint image, uint hw, uint p) {
  uint plane = image * 3u * hw + p;
  return vec3(g_rgb[plane], g_rgb[plane + hw], g_rgb[plane + 2u * hw]);
}

// The gradient through the crossing of pair (x, y), y to the right of or below x, whose edge is e.
void pair_backward(uint image, uint hw, uint kind, uint x, uint y, uint id, uint id_y, vec2 here, vec2 there,
                   PairEdge e) {
  int slot = -1;
  Partials16 g = zero_partials();
  if ((HAS_GMASK || HAS_GRGB) && e.found) {
    uint f = e.front_is_q ? y : x, o = e.front_is_q ? x : y;
    bool moves_other;
    pair_weight(e, moves_other);
    uint moved = moves_other ? o : f;
    // moves_other: out_o += (t - 1/2)(c_f - c_o); else out_f += (1/2 - t)(c_o - c_f): d out / dt = c_f - c_o.
    float g_t = 0.0;
    if (HAS_GMASK) g_t += g_mask[image * hw + moved] * (mask[image * hw + f] - mask[image * hw + o]);
    if (HAS_GRGB) g_t += dot(colour_grad(image, hw, moved), colour(image, hw, f) - colour(image, hw, o));
    PixelTriangle F = pixel_triangle(image, e.front_is_q ? id_y : id);
    uvec4 idx = indices[F.s.mesh.x + F.triangle];
    uint ia = e.edge == 0u ? idx.y : (e.edge == 1u ? idx.z : idx.x);
    uint ib = e.edge == 0u ? idx.z : (e.edge == 1u ? idx.x : idx.y);
    vec3 xa = corner(F.s, ia), xb = corner(F.s, ib);
    vec2 ua = project_camera(xa, F.k), ub = project_camera(xb, F.k);
    vec2 uf = e.front_is_q ? there : here, uo = e.front_is_q ? here : there;
    vec2 d = ub - ua;
    float ef = cross2(d, uf - ua), eo = cross2(d, uo - ua);  // unoriented: t = ef / (ef - eo) either way
    float den = ef - eo;
    float g_ef = g_t * (-eo) / (den * den), g_eo = g_t * ef / (den * den);
    // E(q) = d.x (q.y - a.y) - d.y (q.x - a.x): dE/db = (q.y - a.y, a.x - q.x), dE/da = (b.y - q.y, q.x - b.x).
    vec2 g_ub = g_ef * vec2(uf.y - ua.y, ua.x - uf.x) + g_eo * vec2(uo.y - ua.y, ua.x - uo.x);
    vec2 g_ua = g_ef * vec2(ub.y - uf.y, uf.x - ub.x) + g_eo * vec2(ub.y - uo.y, uo.x - ub.x);
    add_corner(g, screen_backward(g_ua, xa, F.k, g.k), positions[ia].xyz);
    add_corner(g, screen_backward(g_ub, xb, F.k, g.k), positions[ib].xyz);
    slot = int(F.item - image * pc.items_per_image);
  }
  store(image, hw, kind, x, slot, g);
}

// Unit vector a / |a| backward: the gradient of a from that of a / |a|.
vec3 normalize_backward(vec3 a, vec3 g_unit) {
  float len = length(a);
  vec3 u = a / len;
  return (g_unit - u * dot(u, g_unit)) / len;
}


#include "edge_pixels.glsl"

#endif
