# vkpose_layers: the ops (ops/, one family per file with its shaders under shaders/<family>/) and the modules
# built from them (linear, convolution, transformers, deformable attention, optimizers, ...).
add_library(vkpose_layers STATIC
  conv2d_module.cpp
  deformable_transformer.cpp
  distillation.cpp
  graph_conv.cpp
  group_norm.cpp
  linear.cpp
  ms_deform_attn.cpp
  optimizers.cpp
  pose_geometry.cpp
  position_embedding.cpp
  token_sparsification.cpp
  transformer.cpp
  ops/attention.cpp
  ops/batch_norm.cpp
  ops/bilinear_pool.cpp
  ops/conv.cpp
  ops/correlation.cpp
  ops/crop_resize.cpp
  ops/deformable_attention.cpp
  ops/dropout.cpp
  ops/elementary.cpp
  ops/eltwise.cpp
  ops/graph.cpp
  ops/loss.cpp
  ops/matmul.cpp
  ops/norm.cpp
  ops/pool.cpp
  ops/reduce.cpp
  ops/shape.cpp
  ops/softmax.cpp
  ops/sparsemax.cpp)
vkpose_include_root(vkpose_layers runtime layers)
target_link_libraries(vkpose_layers PUBLIC vkpose_runtime)
