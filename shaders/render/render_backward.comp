#version 450
#extension GL_GOOGLE_include_directive : require
// The render node's gradient with respect to each item's pose [R | t] and K' (fx, fy, cx, cy), pixel by pixel:
// one invocation per pixel writes up to three contributions of 16 partials, each with the slot (item in the
// image) it belongs to, which render/render_grad_sum.comp sums per item in a fixed order (deterministic, no
// atomics):
// 0. the surface seen at the pixel: depth, object coordinates and the shaded colour as functions of the triangle's
//    camera-frame corners X_i = R v_i + t and the pixel's ray r = ((u - cx) / fx, (v - cy) / fy, 1): depth
//    z = n.X_0 / n.r with n = (X_1 - X_0) x (X_2 - X_0), barycentrics w_i = r.(X_j x X_k) / r.n, the object point
//    sum_i w_i v_i, and the colour through the interpolated albedo and normal and the Phong terms of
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
layout(constant_id = 5) const bool ANTIALIAS = false;  // the forward antialiased mask and colour (else no pairs)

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
layout(std430, binding = 13) readonly buffer Rgb { float rgb[]; };            // [images, 3, H, W] before antialiasing
layout(std430, binding = 14) readonly buffer GradRgb { float g_rgb[]; };      // of the antialiased image
layout(std430, binding = 15) readonly buffer Attributes { vec4 attributes[]; };  // (n, r), (g, b, u, v) per vertex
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

void main() {
  uint hw = pc.width * pc.height;
  uint x = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  if (x >= hw) return;
  uint row = x / pc.width, column = x - row * pc.width;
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
    bool horizontal = d < 2u, first = (d & 1u) == 0u;  // first: the neighbour is the pair's p
    if (horizontal ? (first ? column == 0u : column + 1u == pc.width) : (first ? row == 0u : row + 1u == pc.height))
      continue;
    uint y = horizontal ? (first ? x - 1u : x + 1u) : (first ? x - pc.width : x + pc.width);
    uint id_y = keys[image * hw + y].x;
    vec2 there = here + (horizontal ? vec2(first ? -1.0 : 1.0, 0.0) : vec2(0.0, first ? -1.0 : 1.0));
    PairEdge e;
    e.found = false;
    if (ANTIALIAS && id_y != id)
      e = first ? pair_edge(image, id_y, id, there, here, horizontal) : pair_edge(image, id, id_y, here, there, horizontal);
    if (!first) {
      owned[horizontal ? 0 : 1] = e;
      owned_ids[horizontal ? 0 : 1] = id_y;
    }
    if (!HAS_GRGB || !e.found) continue;
    bool moves_other;
    float w = pair_weight(e, moves_other);
    bool front_is_here = e.front_is_q == first;
    bool this_moves = moves_other ? !front_is_here : front_is_here;
    // out_moved = c_moved + w (c_other - c_moved): c_moved keeps 1 - w of the moved pixel's gradient, c_other gets w.
    if (this_moves) g_colour -= w * g_own;
    else g_colour += w * colour_grad(image, hw, y);
  }

  // 0: the surface.
  Partials16 g = zero_partials();
  int slot = -1;
  if ((HAS_GDEPTH || HAS_GXYZ || HAS_GRGB) && id != EMPTY_ID) {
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
    vec3 c0 = cross(x1, x2), c1 = cross(x2, x0), c2 = cross(x0, x1);
    vec3 ev = vec3(dot(r, c0), dot(r, c1), dot(r, c2));
    float sum = ev.x + ev.y + ev.z;
    vec3 w = ev / sum;
    vec3 gw = vec3(0.0);  // the barycentrics' gradient
    if (HAS_GXYZ) {
      uint plane = image * 3u * hw + x;
      vec3 go = vec3(g_xyz[plane], g_xyz[plane + hw], g_xyz[plane + 2u * hw]);
      gw += vec3(dot(go, v0), dot(go, v1), dot(go, v2));
    }
    if (HAS_GRGB) {
      // The forward of render/resolve.comp again, then back through it.
      uint flags = pt.s.mesh.z;
      vec4 a0 = attributes[2 * idx.x], a1 = attributes[2 * idx.x + 1];
      vec4 b0 = attributes[2 * idx.y], b1 = attributes[2 * idx.y + 1];
      vec4 d0 = attributes[2 * idx.z], d1 = attributes[2 * idx.z + 1];
      bool smooth_normals = (flags & MESH_HAS_NORMALS) != 0u, coloured = (flags & MESH_HAS_COLORS) != 0u;
      vec3 object = w.x * v0 + w.y * v1 + w.z * v2;
      vec3 n_model = smooth_normals ? w.x * a0.xyz + w.y * b0.xyz + w.z * d0.xyz : cross(v1 - v0, v2 - v0);
      mat3 rot = transpose(mat3(pt.s.r0.xyz, pt.s.r1.xyz, pt.s.r2.xyz));
      vec3 p = rot * object + vec3(pt.s.r0.w, pt.s.r1.w, pt.s.r2.w);
      vec3 m = rot * n_model;
      float flip = dot(m, p) > 0.0 ? -1.0 : 1.0;
      vec3 normal = flip * normalize(m);
      vec3 view = -normalize(p);
      float raw_ndl = dot(normal, view);
      float ndl = max(raw_ndl, 0.0);
      float rdv = max(2.0 * ndl * ndl - 1.0, 0.0);
      float highlight = ndl > 0.0 ? pow(rdv, pc.shininess) : 0.0;
      vec3 albedo = coloured ? w.x * vec3(a0.w, a1.xy) + w.y * vec3(b0.w, b1.xy) + w.z * vec3(d0.w, d1.xy)
                             : vec3(pc.default_r, pc.default_g, pc.default_b);
      float light = pc.ambient + pc.diffuse * ndl;
      vec3 unclamped = albedo * light + pc.specular * highlight;
      vec3 gc = g_colour * vec3(greaterThanEqual(unclamped, vec3(0.0))) * vec3(lessThanEqual(unclamped, vec3(1.0)));
      vec3 g_albedo = gc * light;
      float g_ndl = pc.diffuse * dot(gc, albedo);
      if (ndl > 0.0 && rdv > 0.0) g_ndl += pc.specular * (gc.x + gc.y + gc.z) * pc.shininess * pow(rdv, pc.shininess - 1.0) * 4.0 * ndl;
      if (raw_ndl <= 0.0) g_ndl = 0.0;
      vec3 g_normal = g_ndl * view, g_view = g_ndl * normal;
      vec3 g_p = -normalize_backward(p, g_view);
      vec3 g_m = flip * normalize_backward(m, g_normal);
      // p = R object + t, m = R n_model: into the pose's entries directly, and back into the model frame.
      g.r[0] += g_p * object.x + g_m * n_model.x;
      g.r[1] += g_p * object.y + g_m * n_model.y;
      g.r[2] += g_p * object.z + g_m * n_model.z;
      g.t += g_p;
      vec3 g_object = transpose(rot) * g_p, g_n_model = transpose(rot) * g_m;
      gw += vec3(dot(g_object, v0), dot(g_object, v1), dot(g_object, v2));
      if (smooth_normals) gw += vec3(dot(g_n_model, a0.xyz), dot(g_n_model, b0.xyz), dot(g_n_model, d0.xyz));
      if (coloured) gw += vec3(dot(g_albedo, vec3(a0.w, a1.xy)), dot(g_albedo, vec3(b0.w, b1.xy)), dot(g_albedo, vec3(d0.w, d1.xy)));
    }
    if (HAS_GXYZ || HAS_GRGB) {
      // w_i = E_i / sum(E), E_i = r.c_i: dE_i = (gw_i - w.gw) / sum.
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
  if (column + 1u < pc.width)
    pair_backward(image, hw, 1u, x, x + 1u, id, owned_ids[0], here, here + vec2(1.0, 0.0), owned[0]);
  else
    store(image, hw, 1u, x, -1, zero_partials());
  if (row + 1u < pc.height)
    pair_backward(image, hw, 2u, x, x + pc.width, id, owned_ids[1], here, here + vec2(0.0, 1.0), owned[1]);
  else
    store(image, hw, 2u, x, -1, zero_partials());
}
