// Shared by the windowed pools (max, avg) and their backwards: the push constants (WindowPush in pool.cpp) and
// the geometry of a window.
#ifndef VKPOSE_POOL_WINDOW_GLSL
#define VKPOSE_POOL_WINDOW_GLSL
layout(push_constant) uniform Push {
  uint planes;  // N * C
  uint in_h, in_w, out_h, out_w;
  uint kernel_h, kernel_w, stride_h, stride_w, pad_h, pad_w, dilation_h, dilation_w;
} pc;

// The outputs [x, y) along one axis whose window (taps o * stride - pad + k * dilation, k < kernel) can
// cover input position i; unsigned throughout (i + pad >= 0).
uvec2 covering_outputs(uint i, uint kernel, uint stride, uint pad, uint dilation, uint out_size) {
  uint t = i + pad;
  uint span = (kernel - 1) * dilation;
  uint first = t > span ? (t - span + stride - 1) / stride : 0;
  uint end = min(t / stride + 1, out_size);
  return uvec2(first, max(first, end));
}

// Average pooling's window of output (oh, ow), clipped to the input ([begin, end) per axis), and the divisor of
// its mean, as PyTorch: a window is first clipped to the padded input, which sets the count with padding.
struct AvgWindow {
  ivec2 begin, end;
  float divisor;
};
AvgWindow avg_window(uint oh, uint ow, bool count_include_pad) {
  ivec2 begin = ivec2(oh * pc.stride_h, ow * pc.stride_w) - ivec2(pc.pad_h, pc.pad_w);
  ivec2 end = min(begin + ivec2(pc.kernel_h, pc.kernel_w), ivec2(pc.in_h + pc.pad_h, pc.in_w + pc.pad_w));
  int padded = (end.x - begin.x) * (end.y - begin.y);
  begin = max(begin, ivec2(0));
  end = min(end, ivec2(pc.in_h, pc.in_w));
  int inside = (end.x - begin.x) * (end.y - begin.y);
  return AvgWindow(begin, end, float(count_include_pad ? padded : inside));
}
#endif
