// Convolution geometry shared by the conv kernels: the ConvPush struct of layers/ops/conv.cpp (NCHW tensors,
// weight [O, C/groups, KH, KW]).
#ifndef VKPOSE_CONV_SHAPE_GLSL
#define VKPOSE_CONV_SHAPE_GLSL
struct ConvShape {
  uint N, C, H, W;
  uint O, OH, OW;
  uint KH, KW;
  uint stride_h, stride_w;
  int pad_h, pad_w;
  uint dilation_h, dilation_w;
  uint groups;
  uint channel_tiles;   // workgroups along y per group (tiles of the channels one workgroup owns)
  uint chunk;           // weight gradient: reduction items one workgroup along z sums over
  float alpha;          // activation parameter (ELU)
};
#endif
