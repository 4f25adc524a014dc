#ifndef VKPOSE_TEXTURE_GLSL
#define VKPOSE_TEXTURE_GLSL
// Bilinear, repeating texture lookups of the library's RGBA8 texels (a `texels` buffer the including kernel
// declares); v = 0 is the bottom row of the image. The gradient variant also gives d colour / du and d colour / dv,
// the derivatives of the bilinear blend (it is linear between texel centres, so they jump where uv crosses one).

vec3 texel(uint first, uint w, int x, int y) { return unpackUnorm4x8(texels[first + uint(y) * w + uint(x)]).rgb; }

vec3 sample_texture_grad(ItemSetup s, vec2 uv, out vec3 d_du, out vec3 d_dv) {
  uint w = s.extra.x, h = s.extra.y;
  vec2 f = vec2(fract(uv.x) * float(w), (1.0 - fract(uv.y)) * float(h)) - 0.5;
  vec2 i0 = floor(f);
  vec2 a = f - i0;
  int x0 = int(i0.x), y0 = int(i0.y);
  int xa = (x0 + int(w)) % int(w), xb = (x0 + 1) % int(w);
  int ya = (y0 + int(h)) % int(h), yb = (y0 + 1) % int(h);
  vec3 t00 = texel(s.mesh.w, w, xa, ya), t10 = texel(s.mesh.w, w, xb, ya);
  vec3 t01 = texel(s.mesh.w, w, xa, yb), t11 = texel(s.mesh.w, w, xb, yb);
  vec3 top = mix(t00, t10, a.x), bottom = mix(t01, t11, a.x);
  // f.x = fract(u) w - 1/2, f.y = (1 - fract(v)) h - 1/2.
  d_du = float(w) * mix(t10 - t00, t11 - t01, a.y);
  d_dv = -float(h) * (bottom - top);
  return mix(top, bottom, a.y);
}

vec3 sample_texture(ItemSetup s, vec2 uv) {
  vec3 d_du, d_dv;
  return sample_texture_grad(s, uv, d_du, d_dv);
}

#endif
