#version 450
// Phong with the light at the camera, as shaders/render/resolve.comp; face normals from screen derivatives when
// the mesh has no vertex normals.
layout(location = 0) in vec3 camera_point;
layout(location = 1) in vec3 camera_normal;
layout(location = 2) in vec3 albedo;
layout(location = 3) in vec3 object_point;
layout(push_constant) uniform Push {
  float ambient, diffuse, specular, shininess;
  uint has_normals, has_colors;
  float default_r, default_g, default_b;
} pc;
layout(location = 0) out vec4 out_rgb;
layout(location = 1) out float out_depth;
layout(location = 2) out vec4 out_xyz;
void main() {
  vec3 n = pc.has_normals != 0u ? camera_normal : cross(dFdx(camera_point), dFdy(camera_point));
  float len = length(n);
  n = len > 0.0 ? n / len : vec3(0.0, 0.0, -1.0);
  if (dot(n, camera_point) > 0.0) n = -n;
  vec3 base = pc.has_colors != 0u ? albedo : vec3(pc.default_r, pc.default_g, pc.default_b);
  float n_dot_l = max(dot(n, -normalize(camera_point)), 0.0);
  float r_dot_v = max(2.0 * n_dot_l * n_dot_l - 1.0, 0.0);
  float highlight = n_dot_l > 0.0 ? pow(r_dot_v, pc.shininess) : 0.0;
  out_rgb = vec4(clamp(base * (pc.ambient + pc.diffuse * n_dot_l) + pc.specular * highlight, 0.0, 1.0), 1.0);
  out_depth = camera_point.z;
  out_xyz = vec4(object_point, 1.0);
}
