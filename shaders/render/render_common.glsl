// Shared by the renderer's kernels: the per-item setup record, the push constants, the triangle setup.
//
// Vertices are projected to p = K' P = (u z, v z, z) with K' the (crop-adjusted) intrinsics, pixel coordinates
// (u, v) taken relative to an integer origin near the image centre (small numbers, better precision); pixel
// centres sit at integer (u, v) (OpenCV's convention).
//
// Coverage (raster and tile passes): triangles are clipped at the near plane, then each edge function is
// evaluated from the edge's canonical endpoint (the smaller in (u, v) order) as E = d.x (q.y - b.y) - d.y (q.x - b.x).
// Two triangles sharing an edge then compute exactly negated values (negation commutes with rounding; `precise`
// forbids contraction), and E is exactly 0 at both endpoints, so every pixel centre on a shared edge or vertex
// is claimed by exactly one triangle under the top-left tie rule (equivalent to sampling at q + (eps, eps^2)).
// Depth is camera z, interpolated as 1/z in screen space, tested against [near, far] per pixel.
//
// Attributes (resolve pass) use the homogeneous form (Olano & Greer 1997): E_i = q . (p_j x p_k) of the original
// triangle, whose ratios E_i / sum(E) are the perspective-correct barycentrics, with no division by vertex z.
//
// Lavapipe's cost model shapes the code: it runs both sides of every branch under a mask, a loop runs its body
// once more (masked) than its longest lane needs (do-while loops do not), and a load with a per-lane address costs
// about as much as all the arithmetic around it, far less when few lanes are active. So records every lane of a
// subgroup needs are loaded by one lane and broadcast, and the raster pass leaves near-plane clipping to the tile
// pass instead of carrying it for every triangle.
#ifndef VKPOSE_RENDER_COMMON_GLSL
#define VKPOSE_RENDER_COMMON_GLSL
#extension GL_KHR_shader_subgroup_ballot : require

// One batch item, written by render/setup.comp. 128 bytes.
struct ItemSetup {
  vec4 m0, m1, m2;  // rows of K' [R | t]: p = (dot(m0, X1), dot(m1, X1), dot(m2, X1)) for X1 = (X, 1)
  vec4 r0, r1, r2;  // rows of [R | t], model -> camera (mm)
  uvec4 mesh;       // first triangle, triangle count (0: nothing to draw), flags, first texel
  uvec4 extra;      // texture width, texture height, image index, slot in the image
};
const uint MESH_HAS_NORMALS = 1u;
const uint MESH_HAS_COLORS = 2u;
const uint MESH_HAS_TEXTURE = 4u;
const uint EMPTY_ID = 0xffffffffu;
// Triangle ids: slot in the image << 24 | triangle of the item's mesh (shifts, not divisions, to decode).
const uint TRIANGLE_BITS = 24u;
const uint TRIANGLE_MASK = (1u << TRIANGLE_BITS) - 1u;

// Must match RenderPush in render/renderer.cpp.
layout(push_constant) uniform Push {
  uint width, height;
  int origin_x, origin_y;
  float near_mm, far_mm;
  uint max_triangles;
  uint items_per_image;
  uint items;
  uint mesh_count;
  uint big_capacity;     // entries of the large-triangle list per image
  float ambient, diffuse, specular, shininess;
  float background_r, background_g, background_b;
  float default_r, default_g, default_b;
} pc;

#ifdef SETUPS_BINDING
layout(std430, binding = SETUPS_BINDING) readonly buffer Setups { ItemSetup setups[]; };

// Item b's record when the whole subgroup wants the same one: lane 0 loads, every lane gets it. Call it where all
// lanes are active (lane 0 must be). The pose rows [R | t] only when asked for.
ItemSetup shared_setup(uint b, bool with_pose) {
  ItemSetup s;
  if (gl_SubgroupInvocationID == 0u) {
    s.m0 = setups[b].m0;
    s.m1 = setups[b].m1;
    s.m2 = setups[b].m2;
    s.mesh = setups[b].mesh;
    s.extra = setups[b].extra;
    if (with_pose) {
      s.r0 = setups[b].r0;
      s.r1 = setups[b].r1;
      s.r2 = setups[b].r2;
    }
  }
  s.m0 = subgroupBroadcast(s.m0, 0u);
  s.m1 = subgroupBroadcast(s.m1, 0u);
  s.m2 = subgroupBroadcast(s.m2, 0u);
  s.mesh = subgroupBroadcast(s.mesh, 0u);
  s.extra = subgroupBroadcast(s.extra, 0u);
  if (with_pose) {
    s.r0 = subgroupBroadcast(s.r0, 0u);
    s.r1 = subgroupBroadcast(s.r1, 0u);
    s.r2 = subgroupBroadcast(s.r2, 0u);
  }
  return s;
}
#endif

// K' of the rendered image from the full image's intrinsics (fx, fy, cx, cy) and the crop window (x0, y0, width,
// height): output pixel j's centre sits at x0 - 0.5 + (j + 0.5) * width / W. cx and cy relative to the origin.
vec4 adjusted_intrinsics(vec4 k, vec4 crop, bool has_crop) {
  precise float fx = k.x, fy = k.y, cx = k.z, cy = k.w;
  if (has_crop) {
    precise float sx = float(pc.width) / crop.z, sy = float(pc.height) / crop.w;
    fx *= sx;
    fy *= sy;
    cx = (cx - crop.x + 0.5) * sx - 0.5;
    cy = (cy - crop.y + 0.5) * sy - 0.5;
  }
  cx -= float(pc.origin_x);
  cy -= float(pc.origin_y);
  return vec4(fx, fy, cx, cy);
}

// Row and column of pixel p without an integer division (lavapipe does those one lane at a time).
uvec2 row_column(uint p) {
  uint row = uint((float(p) + 0.5) / float(pc.width));
  row = row * pc.width > p ? row - 1u : ((row + 1u) * pc.width <= p ? row + 1u : row);
  return uvec2(row, p - row * pc.width);
}

vec3 project(ItemSetup s, vec3 x) {
  precise vec3 p;
  p.x = ((s.m0.x * x.x + s.m0.y * x.y) + s.m0.z * x.z) + s.m0.w;
  p.y = ((s.m1.x * x.x + s.m1.y * x.y) + s.m1.z * x.z) + s.m1.w;
  p.z = ((s.m2.x * x.x + s.m2.y * x.y) + s.m2.z * x.z) + s.m2.w;
  return p;
}

// --- coverage ---

struct Edge {
  vec2 base;  // the canonical endpoint
  vec2 dir;   // to the other endpoint, times the sign that makes the inside positive
  bool owns_ties;
};

struct Tri {
  Edge e0, e1, e2;  // e_i is opposite vertex i
  vec3 inv_z;
};

Edge make_edge(vec2 from, vec2 to, float orientation) {
  bool from_is_base = from.x < to.x || (from.x == to.x && from.y < to.y);
  Edge e;
  e.base = from_is_base ? from : to;
  precise vec2 d = (from_is_base ? to : from) - e.base;
  e.dir = (from_is_base ? orientation : -orientation) * d;
  // dE/dx = -dir.y, dE/dy = dir.x: a left edge (dE/dx > 0) or a top edge (dE/dx == 0, dE/dy > 0) owns ties.
  e.owns_ties = e.dir.y < 0.0 || (e.dir.y == 0.0 && e.dir.x > 0.0);
  return e;
}

float edge_value(Edge e, vec2 q) {
  precise float v = e.dir.x * (q.y - e.base.y) - e.dir.y * (q.x - e.base.x);
  return v;
}

// Screen-space triangle of projected vertices u_i (relative to the origin) at camera depths z; false when it has
// no area or is culled (counter-clockwise seen from outside is front, which is a negative area with y down).
bool make_tri(vec2 u0, vec2 u1, vec2 u2, vec3 z, bool cull_back, out Tri t) {
  precise float area = (u1.x - u0.x) * (u2.y - u0.y) - (u1.y - u0.y) * (u2.x - u0.x);
  float orientation = area > 0.0 ? 1.0 : -1.0;
  t.e0 = make_edge(u1, u2, orientation);
  t.e1 = make_edge(u2, u0, orientation);
  t.e2 = make_edge(u0, u1, orientation);
  t.inv_z = 1.0 / z;
  return area != 0.0 && !(cull_back && area > 0.0);
}

bool inside(float e, bool owns_ties) { return e > 0.0 || (e == 0.0 && owns_ties); }

// Covers pixel q (relative to the origin)? Then `depth` is its camera z.
bool covers(Tri t, vec2 q, out float depth) {
  float a = edge_value(t.e0, q), b = edge_value(t.e1, q), c = edge_value(t.e2, q);
  precise float sum = (a + b) + c;
  precise float w = (a * t.inv_z.x + b * t.inv_z.y) + c * t.inv_z.z;
  depth = sum / w;
  return inside(a, t.e0.owns_ties) && inside(b, t.e1.owns_ties) && inside(c, t.e2.owns_ties) && sum > 0.0 &&
         depth >= pc.near_mm && depth <= pc.far_mm;
}

// Where edge front -> back (front.z >= near > back.z) meets the near plane, always computed from the front end
// so both triangles of the edge get the same point.
vec2 near_point(vec3 front, vec3 back) {
  precise float f = (pc.near_mm - front.z) / (back.z - front.z);
  precise vec2 p = front.xy + f * (back.xy - front.xy);
  return p / pc.near_mm;
}

void extend_box(vec2 u, inout vec4 box) {
  box.xy = min(box.xy, u);
  box.zw = max(box.zw, u);
}

// Inclusive pixel bounds (absolute coordinates) of the covered part, clamped to the image; empty when x0 > x1 or
// y0 > y1. Widened by 1/256 pixel so rounding in the projection never drops a centre the edges would claim.
ivec4 pixel_box(vec4 box) {
  vec2 origin = vec2(pc.origin_x, pc.origin_y);
  vec2 limit = vec2(pc.width, pc.height);
  vec2 lo = clamp(ceil(box.xy + origin - 1.0 / 256.0), vec2(0.0), limit);
  vec2 hi = clamp(floor(box.zw + origin + 1.0 / 256.0), vec2(-1.0), limit - 1.0);
  return ivec4(lo, hi);
}

// The part of triangle p0 p1 p2 in front of the near plane as one or two screen triangles (0: none), with the
// pixel box of all of it.
int setup_triangle(vec3 p0, vec3 p1, vec3 p2, bool cull_back, out Tri t0, out Tri t1, out ivec4 pixels) {
  float near = pc.near_mm;
  float zmin = min(p0.z, min(p1.z, p2.z)), zmax = max(p0.z, max(p1.z, p2.z));
  pixels = ivec4(0, 0, -1, -1);
  int count = 0;
  if (zmax < near || zmin > pc.far_mm) return 0;
  vec2 u0 = p0.xy / p0.z, u1 = p1.xy / p1.z, u2 = p2.xy / p2.z;
  vec4 box = vec4(min(u0, min(u1, u2)), max(u0, max(u1, u2)));
  count = make_tri(u0, u1, u2, vec3(p0.z, p1.z, p2.z), cull_back, t0) ? 1 : 0;
  t1 = t0;
  // Rotate so that the vertices behind the plane come last: one behind -> a quad (two triangles), two -> one.
  if (zmin < near) {
    vec3 a = p0, b = p1, c = p2;
    int behind = int(p0.z < near) + int(p1.z < near) + int(p2.z < near);
    bool rotate1 = behind == 1 ? p0.z < near : p1.z >= near;  // puts the odd one out at c (one behind) or a (two)
    bool rotate2 = behind == 1 ? p1.z < near : p2.z >= near;
    if (rotate1) { a = p1; b = p2; c = p0; }
    if (rotate2) { a = p2; b = p0; c = p1; }
    vec3 zs;
    box = vec4(1e30, 1e30, -1e30, -1e30);
    if (behind == 1) {  // a, b in front, c behind: quad a b bc ca
      vec2 ua = a.xy / a.z, ub = b.xy / b.z, ubc = near_point(b, c), uca = near_point(a, c);
      extend_box(ua, box); extend_box(ub, box); extend_box(ubc, box); extend_box(uca, box);
      bool first = make_tri(ua, ub, ubc, vec3(a.z, b.z, near), cull_back, t0);
      bool second = make_tri(ua, ubc, uca, vec3(a.z, near, near), cull_back, t1);
      count = first && second ? 2 : (first || second ? 1 : 0);
      if (!first) t0 = t1;
    } else {  // a in front, b and c behind
      vec2 ua = a.xy / a.z, uab = near_point(a, b), uca = near_point(a, c);
      extend_box(ua, box); extend_box(uab, box); extend_box(uca, box);
      count = make_tri(ua, uab, uca, vec3(a.z, near, near), cull_back, t0) ? 1 : 0;
    }
  }
  if (count > 0) pixels = pixel_box(box);
  return count;
}

// --- attributes ---

vec3 cross_exact(vec3 a, vec3 b) {
  precise vec3 c;
  c.x = a.y * b.z - a.z * b.y;
  c.y = a.z * b.x - a.x * b.z;
  c.z = a.x * b.y - a.y * b.x;
  return c;
}

// Perspective-correct barycentrics of pixel q (relative to the origin) on the original triangle.
vec3 barycentrics(vec3 p0, vec3 p1, vec3 p2, vec2 q) {
  vec3 qh = vec3(q, 1.0);
  vec3 e = vec3(dot(qh, cross_exact(p1, p2)), dot(qh, cross_exact(p2, p0)), dot(qh, cross_exact(p0, p1)));
  return e / (e.x + e.y + e.z);
}

#endif
