#version 450
#extension GL_GOOGLE_include_directive : require
// Shades the covered pixels listed by render/resolve_list.comp: the winning triangle's perspective-correct
// barycentrics (homogeneous form, see render_common.glsl), object coordinates, the camera-frame normal, the albedo
// (texture, vertex colour or the default) and Phong shading with the light at the camera. A few workgroups per
// image walk its list, so lanes only ever hold covered pixels (on lavapipe an empty lane costs as much as a full
// one).
#define SETUPS_BINDING 1
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool NORMALS = false;
layout(constant_id = 1) const bool INSTANCES = false;
layout(constant_id = 2) const bool TEXTURES = false;  // some mesh of the library has a texture
layout(constant_id = 4) const bool SCENES = false;  // several items per image
layout(constant_id = 5) const bool COLOR_TENSOR = false;  // albedo from the Colors binding for every mesh

layout(std430, binding = 0) readonly buffer Keys { uvec2 keys[]; };  // (id, depth bits) per pixel
layout(std430, binding = 2) readonly buffer Indices { uvec4 indices[]; };
layout(std430, binding = 3) readonly buffer Positions { vec4 positions[]; };
layout(std430, binding = 4) readonly buffer Attributes { vec4 attributes[]; };  // (n, r), (g, b, u, v) per vertex
layout(std430, binding = 5) readonly buffer Texels { uint texels[]; };
layout(std430, binding = 6) writeonly buffer Rgb { float rgb[]; };         // [images, 3, H, W]
layout(std430, binding = 7) writeonly buffer Depth { float depth_mm[]; };  // [images, 1, H, W]
layout(std430, binding = 8) writeonly buffer Mask { float mask[]; };       // [images, 1, H, W]
layout(std430, binding = 9) writeonly buffer Xyz { float xyz[]; };         // [images, 3, H, W], model frame
layout(std430, binding = 10) writeonly buffer Normals { float normals[]; };  // [images, 3, H, W], camera frame
layout(std430, binding = 11) writeonly buffer Instances { int instances[]; };  // [images, 1, H, W]
layout(std430, binding = 12) readonly buffer List { uint list[]; };        // [images, H * W] covered pixels
layout(std430, binding = 13) readonly buffer Counters { uint counters[]; };  // [images, 4]: word 2 = list length
layout(std430, binding = 14) readonly buffer Colors { float colors[]; };  // [library vertices, 3] (COLOR_TENSOR)

vec3 vertex_color(uint v) { return vec3(colors[3u * v], colors[3u * v + 1u], colors[3u * v + 2u]); }

#include "texture.glsl"

void main() {
  uint hw = pc.width * pc.height;
  uint image = gl_WorkGroupID.y;
  uint count = counters[4 * image + 2];
  ItemSetup first = shared_setup(image * pc.items_per_image, true);
  uint stride = gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  uint i = gl_GlobalInvocationID.x;
  do {  // do-while: lavapipe runs a for loop's body once more than needed
    bool live = i < count;
    uint p = live ? list[image * hw + i] : 0u;
    uint pixel = image * hw + p;
    uvec2 key = keys[pixel];
    uint id = live ? key.x : 0u;  // idle lanes shade triangle 0 of the first item and store nothing
    uint slot = id >> TRIANGLE_BITS, triangle = id & TRIANGLE_MASK;
    ItemSetup s = first;
    if (SCENES && slot != 0u) s = setups[image * pc.items_per_image + slot];  // lanes of another item
    uvec4 idx = indices[s.mesh.x + triangle];
    vec3 a = positions[idx.x].xyz, b = positions[idx.y].xyz, c = positions[idx.z].xyz;
    vec4 a0 = attributes[2 * idx.x], a1 = attributes[2 * idx.x + 1];
    vec4 b0 = attributes[2 * idx.y], b1 = attributes[2 * idx.y + 1];
    vec4 c0 = attributes[2 * idx.z], c1 = attributes[2 * idx.z + 1];

    uvec2 rc = row_column(p);
    uint row = rc.x, column = rc.y;
    vec2 q = vec2(int(column) - pc.origin_x, int(row) - pc.origin_y);
    vec3 w = barycentrics(project(s, a), project(s, b), project(s, c), q);
    vec3 object = w.x * a + w.y * b + w.z * c;
    uint flags = s.mesh.z;
    vec3 n = (flags & MESH_HAS_NORMALS) != 0u ? w.x * a0.xyz + w.y * b0.xyz + w.z * c0.xyz : cross(b - a, c - a);
    mat3 rot = transpose(mat3(s.r0.xyz, s.r1.xyz, s.r2.xyz));
    vec3 camera_point = rot * object + vec3(s.r0.w, s.r1.w, s.r2.w);
    vec3 normal = rot * n;
    float len = length(normal);
    normal = len > 0.0 ? normal / len : vec3(0.0, 0.0, -1.0);
    if (dot(normal, camera_point) > 0.0) normal = -normal;  // the side facing the camera
    vec3 albedo = (flags & MESH_HAS_COLORS) != 0u
                      ? w.x * vec3(a0.w, a1.xy) + w.y * vec3(b0.w, b1.xy) + w.z * vec3(c0.w, c1.xy)
                      : vec3(pc.default_r, pc.default_g, pc.default_b);
    if (COLOR_TENSOR)
      albedo = w.x * vertex_color(idx.x) + w.y * vertex_color(idx.y) + w.z * vertex_color(idx.z);
    if (TEXTURES && (flags & MESH_HAS_TEXTURE) != 0u)
      albedo = sample_texture(s, w.x * a1.zw + w.y * b1.zw + w.z * c1.zw);
    // Light and viewer at the camera: L = V, and R . V = 2 (N . L)^2 - 1.
    float n_dot_l = max(dot(normal, -normalize(camera_point)), 0.0);
    float r_dot_v = max(2.0 * n_dot_l * n_dot_l - 1.0, 0.0);
    float highlight = n_dot_l > 0.0 ? pow(r_dot_v, pc.shininess) : 0.0;
    vec3 color = clamp(albedo * (pc.ambient + pc.diffuse * n_dot_l) + pc.specular * highlight, 0.0, 1.0);

    if (live) {
      uint plane = image * 3u * hw + p;
      rgb[plane] = color.r;
      rgb[plane + hw] = color.g;
      rgb[plane + 2u * hw] = color.b;
      depth_mm[pixel] = uintBitsToFloat(key.y);
      mask[pixel] = 1.0;
      xyz[plane] = object.x;
      xyz[plane + hw] = object.y;
      xyz[plane + 2u * hw] = object.z;
      if (NORMALS) {
        normals[plane] = normal.x;
        normals[plane + hw] = normal.y;
        normals[plane + 2u * hw] = normal.z;
      }
      if (INSTANCES) instances[pixel] = int(slot) + 1;
    }
    i += stride;
  } while (i < count);
}
