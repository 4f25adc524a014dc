// Silhouette edges between neighbouring pixels, for the antialiasing pass and its gradient (render/antialias.comp,
// render/render_backward.comp). The method is that of Laine et al. 2020, "Modular Primitives for
// High-Performance Differentiable Rendering" (nvdiffrast's antialiasing), in our own formulation:
//
// For two pixels p, q side by side (a horizontal or a vertical pair) that show different triangles (or one shows
// none), the front triangle F is the one nearer the camera at the pair's midpoint (its plane extended there), and
// f is the pixel that shows it, o the other. The segment f -> o leaves F through one edge; it counts unless o shows
// the triangle across that edge in the mesh (then the surface goes on, whichever way that triangle faces), and
// when it lies closer to
// perpendicular to the pair than to parallel (horizontal pairs take the steeper edges, vertical pairs the
// flatter ones, so each edge blends along one axis). With the crossing at t in [0, 1] from f to o, F covers the
// part of o's pixel from the midpoint to the crossing, t - 1/2 of it when t > 1/2, and leaves 1/2 - t of f's
// pixel uncovered when t < 1/2: that pixel's value moves by that fraction towards the other's. The result is
// continuous in the pose (also when the edge passes a pixel centre and the pixels' triangles change) and its
// derivative through t is what moves the silhouette in the gradient.
//
// Needs: render_common.glsl with SETUPS_BINDING, the Indices, Positions, Neighbours, Intrinsics and Crops
// buffers and the HAS_CROP constant; kernels call load_first_item first.
#ifndef VKPOSE_RENDER_EDGES_GLSL
#define VKPOSE_RENDER_EDGES_GLSL

struct PairEdge {
  bool found;
  bool front_is_q;  // the front triangle is q's (else p's)
  uint item;        // the front triangle's batch item
  uint triangle;    // within the item's mesh
  uint edge;        // the crossed edge, opposite corner `edge`
  float t;          // crossing parameter from the front pixel to the other, in [0, 1]
};

vec3 to_camera(ItemSetup s, vec3 x) {
  vec4 x1 = vec4(x, 1.0);
  return vec3(dot(s.r0, x1), dot(s.r1, x1), dot(s.r2, x1));
}

vec3 corner(ItemSetup s, uint vertex) { return to_camera(s, positions[vertex].xyz); }

// The triangle of pixel id `id` in image `image`: its item and the camera-frame corners.
struct PixelTriangle {
  uint item;
  uint triangle;
  ItemSetup s;
  vec4 k;           // K' (adjusted_intrinsics)
  vec3 x0, x1, x2;  // camera frame (mm)
};

// The image's first item (every item of a one-item image), loaded once per subgroup by load_first_item: the
// records most pixels need, without a per-lane load of each (lavapipe's costly kind).
ItemSetup first_setup;
vec4 first_k;

// Call where all lanes of the subgroup are active and work on the same image.
void load_first_item(uint image) {
  uint item = image * pc.items_per_image;
  first_setup = shared_setup(item, true);
  vec4 k = vec4(0.0);
  if (gl_SubgroupInvocationID == 0u)
    k = adjusted_intrinsics(intrinsics[item], HAS_CROP ? crops[item] : vec4(1.0), HAS_CROP);
  first_k = subgroupBroadcast(k, 0u);
}

PixelTriangle pixel_triangle(uint image, uint id) {
  PixelTriangle pt;
  uint slot = id >> TRIANGLE_BITS;
  pt.triangle = id & TRIANGLE_MASK;
  pt.item = image * pc.items_per_image + slot;
  pt.s = first_setup;
  pt.k = first_k;
  if (slot != 0u) {
    pt.s = setups[pt.item];
    pt.k = adjusted_intrinsics(intrinsics[pt.item], HAS_CROP ? crops[pt.item] : vec4(1.0), HAS_CROP);
  }
  uvec4 idx = indices[pt.s.mesh.x + pt.triangle];
  pt.x0 = corner(pt.s, idx.x);
  pt.x1 = corner(pt.s, idx.y);
  pt.x2 = corner(pt.s, idx.z);
  return pt;
}

// Screen position (relative to the origin) of camera point x under K' = (fx, fy, cx, cy), cx and cy relative.
vec2 project_camera(vec3 x, vec4 k) { return vec2(k.x * x.x / x.z + k.z, k.y * x.y / x.z + k.w); }

// Camera-frame depth of the plane of triangle (x0, x1, x2) along the ray of relative pixel position m under K'.
float plane_depth(vec3 x0, vec3 x1, vec3 x2, vec2 m, vec4 k) {
  vec3 r = vec3((m.x - k.z) / k.x, (m.y - k.w) / k.y, 1.0);
  vec3 n = cross(x1 - x0, x2 - x0);
  float d = dot(n, r);
  return d != 0.0 ? dot(n, x0) / d : 0.0;
}

float cross2(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

// The pair (p, q): q is p's right neighbour (horizontal) or the one below. ids are the keys' triangle ids.
PairEdge pair_edge(uint image, uint id_p, uint id_q, vec2 p, vec2 q, bool horizontal) {
  PairEdge e;
  e.found = false;
  e.front_is_q = false;
  e.item = 0u;
  e.triangle = 0u;
  e.edge = 0u;
  e.t = 0.0;
  if (id_p == id_q) return e;
  bool has_p = id_p != EMPTY_ID, has_q = id_q != EMPTY_ID;
  PixelTriangle tp, tq;
  if (has_p) tp = pixel_triangle(image, id_p);
  if (has_q) tq = pixel_triangle(image, id_q);
  bool front_q = !has_p;
  if (has_p && has_q) {
    vec2 m = 0.5 * (p + q);
    float zp = plane_depth(tp.x0, tp.x1, tp.x2, m, tp.k), zq = plane_depth(tq.x0, tq.x1, tq.x2, m, tq.k);
    front_q = zq > 0.0 && (zq < zp || !(zp > 0.0));
  }
  PixelTriangle F = front_q ? tq : tp;
  vec4 k = F.k;
  vec2 f = front_q ? q : p, o = front_q ? p : q;
  if (min(F.x0.z, min(F.x1.z, F.x2.z)) < pc.near_mm) return e;
  vec2 u0 = project_camera(F.x0, k), u1 = project_camera(F.x1, k), u2 = project_camera(F.x2, k);
  float area = cross2(u1 - u0, u2 - u0);
  if (area == 0.0) return e;
  float orient = area > 0.0 ? 1.0 : -1.0;
  // Edge i runs from corner i+1 to corner i+2; E > 0 inside.
  vec2 us[3] = vec2[3](u0, u1, u2);
  float best = 2.0;
  uint best_edge = 0u;
  for (uint i = 0u; i < 3u; ++i) {
    vec2 a = us[(i + 1u) % 3u], b = us[(i + 2u) % 3u];
    float ef = orient * cross2(b - a, f - a), eo = orient * cross2(b - a, o - a);
    if (eo < 0.0 && ef >= 0.0) {
      float t = ef / (ef - eo);
      if (t < best) {
        best = t;
        best_edge = i;
      }
    }
  }
  if (best > 1.0) return e;
  vec2 d = us[(best_edge + 2u) % 3u] - us[(best_edge + 1u) % 3u];
  if (horizontal ? abs(d.y) < abs(d.x) : abs(d.x) <= abs(d.y)) return e;
  // An edge inside the surface: the other pixel shows the triangle across it.
  int nb = neighbours[F.s.mesh.x + F.triangle][best_edge];
  uint id_o = front_q ? id_p : id_q;
  if (nb >= 0 && id_o == (((F.item - image * pc.items_per_image) << TRIANGLE_BITS) | uint(nb))) return e;
  e.found = true;
  e.front_is_q = front_q;
  e.item = F.item;
  e.triangle = F.triangle;
  e.edge = best_edge;
  e.t = best;
  return e;
}

// The antialiasing weight of a found pair and whether it moves the other pixel (else the front one).
float pair_weight(PairEdge e, out bool moves_other) {
  moves_other = e.t > 0.5;
  return moves_other ? e.t - 0.5 : 0.5 - e.t;
}

// Pixel x's neighbour d (0 left, 1 right, 2 up, 3 down) and their pair, which is always (left or upper pixel,
// right or lower pixel), as the antialiasing (render/antialias.comp) and its gradient
// (render/render_backward_edges.comp) walk them.
struct Neighbour {
  bool inside;      // in the image (else nothing else is set)
  uint y, id;       // its pixel and the triangle id it shows
  vec2 at;          // its position relative to the origin
  PairEdge e;       // the pair's edge; e.found false when the pair blends nothing
  bool this_moves;  // with e.found: the antialiasing moves pixel x towards y (else y towards x)
  float w;          // with e.found: by this weight
};

Neighbour neighbour(uint image, uint hw, uint x, uint row, uint column, vec2 here, uint id, uint d) {
  Neighbour n;
  n.e.found = false;
  bool horizontal = d < 2u, first = (d & 1u) == 0u;  // first: the neighbour is the pair's p
  n.inside = !(horizontal ? (first ? column == 0u : column + 1u == pc.width)
                          : (first ? row == 0u : row + 1u == pc.height));
  if (!n.inside) return n;
  n.y = horizontal ? (first ? x - 1u : x + 1u) : (first ? x - pc.width : x + pc.width);
  n.id = keys[image * hw + n.y].x;
  n.at = here + (horizontal ? vec2(first ? -1.0 : 1.0, 0.0) : vec2(0.0, first ? -1.0 : 1.0));
  if (n.id == id) return n;
  n.e = first ? pair_edge(image, n.id, id, n.at, here, horizontal) : pair_edge(image, id, n.id, here, n.at, horizontal);
  if (!n.e.found) return n;
  bool moves_other;
  n.w = pair_weight(n.e, moves_other);
  bool front_is_here = n.e.front_is_q == first;
  n.this_moves = moves_other ? !front_is_here : front_is_here;
  return n;
}

#endif
