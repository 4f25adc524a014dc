#version 450
#extension GL_GOOGLE_include_directive : require
// The render node's gradient with respect to each item's pose [R | t] and K' (fx, fy, cx, cy), pixel by pixel:
// one invocation per pixel writes up to three contributions of 16 partials, each with the slot (item in the
// image) it belongs to, which render/render_grad_sum.comp sums per item in a fixed order (deterministic, no
// atomics):
// 0. the surface seen at the pixel: depth and object coordinates as functions of the triangle's camera-frame
//    corners X_i = R v_i + t and the pixel's ray r = ((u - cx) / fx, (v - cy) / fy, 1): depth z = n.X_0 / n.r with
//    n = (X_1 - X_0) x (X_2 - X_0), object point sum_i w_i v_i with barycentrics w_i = r.(X_j x X_k) / r.n;
// 1, 2. the antialiased mask's pairs with the right and the lower neighbour (render/edges.glsl): through the
//    crossing t = E(f) / (E(f) - E(o)) of the edge function of the edge's projected corners.
#define SETUPS_BINDING 1
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;
layout(constant_id = 1) const bool HAS_GMASK = false;
layout(constant_id = 2) const bool HAS_GDEPTH = false;
layout(constant_id = 3) const bool HAS_GXYZ = false;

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
layout(std430, binding = 11) writeonly buffer Partials { float partials[]; };  // [images, 3, 16, H, W]
layout(std430, binding = 12) writeonly buffer Slots { int slots[]; };          // [images, 3, H, W], -1: none
#include "edges.glsl"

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

void store(uint image, uint hw, uint kind, uint p, int slot, Partials16 g) {
  uint base = (image * 3u + kind) * 16u * hw + p;
  for (uint row = 0u; row < 3u; ++row) {
    for (uint c = 0u; c < 3u; ++c) partials[base + (4u * row + c) * hw] = g.r[c][row];
    partials[base + (4u * row + 3u) * hw] = g.t[row];
  }
  for (uint j = 0u; j < 4u; ++j) partials[base + (12u + j) * hw] = g.k[j];
  slots[(image * 3u + kind) * hw + p] = slot;
}

Partials16 zero_partials() {
  Partials16 g;
  g.r = mat3(0.0);
  g.t = vec3(0.0);
  g.k = vec4(0.0);
  return g;
}

// The pair (x, y) with y to the right of or below x.
void pair_backward(uint image, uint hw, uint kind, uint x, uint y, uint id, vec2 here, vec2 there, bool horizontal) {
  int slot = -1;
  Partials16 g = zero_partials();
  uint id_y = keys[image * hw + y].x;
  PairEdge e = pair_edge(image, id, id_y, here, there, horizontal);
  if (HAS_GMASK && e.found) {
    uint f = e.front_is_q ? y : x, o = e.front_is_q ? x : y;
    bool moves_other;
    pair_weight(e, moves_other);
    float diff = mask[image * hw + f] - mask[image * hw + o];
    // moves_other: out_o += (t - 1/2)(c_f - c_o); else out_f += (1/2 - t)(c_o - c_f).
    float g_t = moves_other ? g_mask[image * hw + o] * diff : g_mask[image * hw + f] * diff;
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

void main() {
  uint hw = pc.width * pc.height;
  uint x = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  if (x >= hw) return;
  uint row = x / pc.width, column = x - row * pc.width;
  vec2 here = vec2(int(column) - pc.origin_x, int(row) - pc.origin_y);
  uint id = keys[image * hw + x].x;

  // 0: the surface.
  Partials16 g = zero_partials();
  int slot = -1;
  if ((HAS_GDEPTH || HAS_GXYZ) && id != EMPTY_ID) {
    PixelTriangle pt = pixel_triangle(image, id);
    uvec4 idx = indices[pt.s.mesh.x + pt.triangle];
    vec3 v0 = positions[idx.x].xyz, v1 = positions[idx.y].xyz, v2 = positions[idx.z].xyz;
    vec4 k = pt.k;
    vec3 r = vec3((here.x - k.z) / k.x, (here.y - k.w) / k.y, 1.0);
    vec3 x0 = pt.x0, x1 = pt.x1, x2 = pt.x2;
    vec3 g0 = vec3(0.0), g1 = vec3(0.0), g2 = vec3(0.0), g_r = vec3(0.0);
    if (HAS_GDEPTH) {
      float gz = g_depth[image * hw + x];
      vec3 e1 = x1 - x0, e2 = x2 - x0;
      vec3 n = cross(e1, e2);
      float nr = dot(n, r), z = dot(n, x0) / nr;
      vec3 g_n = gz / nr * (x0 - z * r);
      g0 += gz / nr * n - cross(e2, g_n) - cross(g_n, e1);
      g1 += cross(e2, g_n);
      g2 += cross(g_n, e1);
      g_r -= gz * z / nr * n;
    }
    if (HAS_GXYZ) {
      uint plane = image * 3u * hw + x;
      vec3 go = vec3(g_xyz[plane], g_xyz[plane + hw], g_xyz[plane + 2u * hw]);
      vec3 c0 = cross(x1, x2), c1 = cross(x2, x0), c2 = cross(x0, x1);
      vec3 ev = vec3(dot(r, c0), dot(r, c1), dot(r, c2));
      float sum = ev.x + ev.y + ev.z;
      vec3 w = ev / sum;
      vec3 gw = vec3(dot(go, v0), dot(go, v1), dot(go, v2));
      vec3 ge = (gw - dot(w, gw)) / sum;
      g_r += ge.x * c0 + ge.y * c1 + ge.z * c2;
      vec3 gc0 = ge.x * r, gc1 = ge.y * r, gc2 = ge.z * r;
      g1 += cross(x2, gc0) + cross(gc2, x0);
      g2 += cross(gc0, x1) + cross(x0, gc1);
      g0 += cross(gc1, x2) + cross(x1, gc2);
    }
    add_corner(g, g0, v0);
    add_corner(g, g1, v1);
    add_corner(g, g2, v2);
    // r.x = (u - cx) / fx: dr.x/dfx = -r.x / fx, dr.x/dcx = -1 / fx.
    g.k += vec4(-g_r.x * r.x / k.x, -g_r.y * r.y / k.y, -g_r.x / k.x, -g_r.y / k.y);
    slot = int(pt.item - image * pc.items_per_image);
  }
  store(image, hw, 0u, x, slot, g);

  // 1, 2: the pairs this pixel owns.
  if (column + 1u < pc.width) pair_backward(image, hw, 1u, x, x + 1u, id, here, here + vec2(1.0, 0.0), true);
  else store(image, hw, 1u, x, -1, zero_partials());
  if (row + 1u < pc.height) pair_backward(image, hw, 2u, x, x + pc.width, id, here, here + vec2(0.0, 1.0), false);
  else store(image, hw, 2u, x, -1, zero_partials());
}
