// Read-only float inputs of a kernel with a texel variant (see docs/adding-an-op.md): a <name>.comp with the line
// "// texel variant: ..." is compiled twice (cmake/shaders.cmake), with OPERAND_TEXELS=0 and, as <name>_texels, 1.
//   FLOAT_INPUT(binding, Block, x);   declares input x: a storage buffer, or an R32F texel buffer (samplerBuffer)
//   LOAD(x, i)                        reads its float i
// On lavapipe a texel fetch inside a loop costs a fraction of a storage-buffer load; the op picks the variant
// with read_as_texels() (layers/ops/op_support.h).
#ifndef VKPOSE_OPERANDS_GLSL
#define VKPOSE_OPERANDS_GLSL
#ifndef OPERAND_TEXELS
#error "define OPERAND_TEXELS (0 or 1) before including operands.glsl"
#endif
#if OPERAND_TEXELS
#define FLOAT_INPUT(binding_, Block_, name_) layout(binding = binding_) uniform samplerBuffer name_
#define LOAD(name_, i_) texelFetch(name_, int(i_)).r
#else
#define FLOAT_INPUT(binding_, Block_, name_) layout(std430, binding = binding_) readonly buffer Block_ { float name_[]; }
#define LOAD(name_, i_) name_[i_]
#endif
#endif
