#version 450
#extension GL_GOOGLE_include_directive : require
// The render node's gradient at the covered pixels (render/resolve_list.comp's list, a few workgroups per image
// walking it): the surface seen at the pixel (contribution 0, see render/render_backward.glsl).
#include "render_backward.glsl"

void main() {
  uint hw = pc.width * pc.height;
  uint image = gl_WorkGroupID.y;
  load_first_item(image);
  uint count = counters[4 * image + 2];
  uint stride = gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  uint i = gl_GlobalInvocationID.x;
  do {  // do-while: lavapipe runs a for loop's body once more than needed
  bool live = i < count;
  uint x = live ? list[image * hw + i] : 0u;
  uvec2 rc = row_column(x);
  uint row = rc.x, column = rc.y;
  vec2 here = vec2(int(column) - pc.origin_x, int(row) - pc.origin_y);
  uint id = live ? keys[image * hw + x].x : EMPTY_ID;

  // The colour's gradient: at edge pixels (with antialiasing) as render/render_backward_edges.comp moved it.
  bool edge = ANTIALIAS && on_an_edge(image, hw, x, row, column);
  vec3 g_colour = vec3(0.0);
  if (HAS_GRGB) {
    uint plane = image * 3u * hw + x;
    g_colour = edge ? vec3(g_rgb_moved[plane], g_rgb_moved[plane + hw], g_rgb_moved[plane + 2u * hw])
                    : colour_grad(image, hw, x);
  }

  // 0: the surface.
  Partials16 g = zero_partials();
  int slot = -1;
  if ((HAS_GDEPTH || HAS_GXYZ || HAS_GRGB || HAS_GNORMALS) && id != EMPTY_ID) {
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
    if (HAS_GRGB || HAS_GNORMALS) {
      // The forward of render/resolve.comp again, then back through it.
      uint flags = pt.s.mesh.z;
      vec4 a0 = attributes[2 * idx.x], a1 = attributes[2 * idx.x + 1];
      vec4 b0 = attributes[2 * idx.y], b1 = attributes[2 * idx.y + 1];
      vec4 d0 = attributes[2 * idx.z], d1 = attributes[2 * idx.z + 1];
      bool smooth_normals = (flags & MESH_HAS_NORMALS) != 0u;
      bool coloured = COLOR_TENSOR || (flags & MESH_HAS_COLORS) != 0u;
      vec3 col0 = COLOR_TENSOR ? vertex_color(idx.x) : vec3(a0.w, a1.xy);
      vec3 col1 = COLOR_TENSOR ? vertex_color(idx.y) : vec3(b0.w, b1.xy);
      vec3 col2 = COLOR_TENSOR ? vertex_color(idx.z) : vec3(d0.w, d1.xy);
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
      vec3 albedo = coloured ? w.x * col0 + w.y * col1 + w.z * col2 : vec3(pc.default_r, pc.default_g, pc.default_b);
      // A texture replaces the colour: albedo = T(sum_i w_i uv_i), d albedo / d w_i = dT/du u_i + dT/dv v_i.
      bool textured = TEXTURES && (flags & MESH_HAS_TEXTURE) != 0u;
      vec3 d_du = vec3(0.0), d_dv = vec3(0.0);
      if (textured) albedo = sample_texture_grad(pt.s, w.x * a1.zw + w.y * b1.zw + w.z * d1.zw, d_du, d_dv);
      float light = pc.ambient + pc.diffuse * ndl;
      vec3 g_albedo = vec3(0.0), g_normal = vec3(0.0), g_p = vec3(0.0);
      if (HAS_GRGB) {
        vec3 unclamped = albedo * light + pc.specular * highlight;
        vec3 gc = g_colour * vec3(greaterThanEqual(unclamped, vec3(0.0))) * vec3(lessThanEqual(unclamped, vec3(1.0)));
        g_albedo = gc * light;
        float g_ndl = pc.diffuse * dot(gc, albedo);
        if (ndl > 0.0 && rdv > 0.0)
          g_ndl += pc.specular * (gc.x + gc.y + gc.z) * pc.shininess * pow(rdv, pc.shininess - 1.0) * 4.0 * ndl;
        if (raw_ndl <= 0.0) g_ndl = 0.0;
        g_normal = g_ndl * view;
        g_p = -normalize_backward(p, g_ndl * normal);
      }
      if (HAS_GNORMALS) {  // the normals output itself (not antialiased)
        uint plane = image * 3u * hw + x;
        g_normal += vec3(g_normals[plane], g_normals[plane + hw], g_normals[plane + 2u * hw]);
      }
      vec3 g_m = flip * normalize_backward(m, g_normal);
      // p = R object + t, m = R n_model: into the pose's entries directly, and back into the model frame.
      g.r[0] += g_p * object.x + g_m * n_model.x;
      g.r[1] += g_p * object.y + g_m * n_model.y;
      g.r[2] += g_p * object.z + g_m * n_model.z;
      g.t += g_p;
      vec3 g_object = transpose(rot) * g_p, g_n_model = transpose(rot) * g_m;
      gw += vec3(dot(g_object, v0), dot(g_object, v1), dot(g_object, v2));
      if (smooth_normals) gw += vec3(dot(g_n_model, a0.xyz), dot(g_n_model, b0.xyz), dot(g_n_model, d0.xyz));
      if (textured)
        gw += dot(g_albedo, d_du) * vec3(a1.z, b1.z, d1.z) + dot(g_albedo, d_dv) * vec3(a1.w, b1.w, d1.w);
      else if (coloured)
        gw += vec3(dot(g_albedo, col0), dot(g_albedo, col1), dot(g_albedo, col2));
      if (COLOUR_GRAD && live) {  // albedo = sum_i w_i c_i: vertex i's colour gets w_i g_albedo
        int e = colour_exponent(uintBitsToFloat(largest[0]));
        for (uint c = 0u; c < 3u; ++c) {
          add_fixed(3u * idx.x + c, w.x * g_albedo[c], e);
          add_fixed(3u * idx.y + c, w.y * g_albedo[c], e);
          add_fixed(3u * idx.z + c, w.z * g_albedo[c], e);
        }
      }
    }
    if (HAS_GXYZ || HAS_GRGB || HAS_GNORMALS) {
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
  if (live) store(image, hw, 0u, x, slot, g);
  i += stride;
  } while (i < count);
  write_group_sum(image, 0u);
}
