#version 450
// Vulkan's own graphics pipeline with the compute renderer's camera model (see render/graphics_raster.cpp): the
// item's clip matrix maps the OpenCV camera frame to Vulkan clip space, camera z is carried to the fragment.
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec3 color;
struct Item {
  mat4 clip;  // clip = P * [R | t]
  vec4 r0, r1, r2;  // rows of [R | t]
};
layout(std430, set = 0, binding = 0) readonly buffer Items { Item items[]; };
layout(location = 0) out vec3 camera_point;
layout(location = 1) out vec3 camera_normal;
layout(location = 2) out vec3 albedo;
layout(location = 3) out vec3 object_point;
void main() {
  Item it = items[gl_InstanceIndex];
  vec4 x = vec4(position, 1.0);
  camera_point = vec3(dot(it.r0, x), dot(it.r1, x), dot(it.r2, x));
  camera_normal = vec3(dot(it.r0.xyz, normal), dot(it.r1.xyz, normal), dot(it.r2.xyz, normal));
  albedo = color;
  object_point = position;
  gl_Position = it.clip * x;
}
