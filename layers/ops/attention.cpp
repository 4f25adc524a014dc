#include "layers/ops/attention.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "layers/ops/matmul.h"
#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

constexpr const char* kOp = "scaled_dot_product_attention";

struct AttentionPush {
  uint32_t heads, lq, lk;
  uint32_t rows, chunks;
  float scale;
  uint32_t mask_strides[4];  // b, h, q, k
};

// The per-row kernels keep up to this many columns of a row in registers; wider rows are split into column
// chunks, one invocation each (CHUNK in attention_common.glsl).
constexpr int64_t kChunk = 128;

// The GPU-profile kernels: WG rows per workgroup, TILE rows of the other side per shared-memory tile (two
// tiles of TILE x 128 floats: 16 KiB, within every device's 32 KiB minimum). WG >= TILE: the dK / dV kernel
// loads a tile's statistics with one invocation per row.
constexpr uint32_t kTiledGroup = 32;
constexpr uint32_t kTile = 16;

// Everything the forward and the backward share.
struct Attention {
  Tensor q, k, v, key_mask, add_mask, out, stat;
  AttentionKind kind = AttentionKind::Softmax;
  int64_t batch = 0, heads = 0, lq = 0, lk = 0, d = 0, dv = 0;
  float scale = 1.0f;
  Shape mask_shape4;  // the additive mask seen as rank 4 against [B, H, Lq, Lk]
  uint32_t mask_strides[4] = {};
  bool tiled = false;  // GPU profile and both head dimensions fit the shared-memory tiles
  // CPU profile, softmax, head dimensions multiples of 8 up to kChunk: the *_multirow kernels, where a lane owns
  // several rows so that each row of the other side it loads serves all of them.
  bool multirow = false;
};

// Rows per lane of the multirow kernels: on lavapipe at ViT's shapes (B 2, H 6, L 197, D 64) 4 beat 1 and 2 and
// matched 8 (whose rows spill), for all three kernels; each then runs 3-4x faster than the per-row kernel.
constexpr uint32_t kMultirowRows = 4;

// KIND, HAS_KEY_MASK, HAS_ADD_MASK, D, DV (attention_common.glsl), then WG, TILE for the tiled kernels. The
// head dimensions are specialization constants: a model has few, and the kernels' row loops then unroll.
std::vector<uint32_t> spec_constants(const Attention& a) {
  std::vector<uint32_t> spec = {uint32_t(a.kind == AttentionKind::Sparsemax), uint32_t(a.key_mask.valid()),
                                uint32_t(a.add_mask.valid()), uint32_t(a.d), uint32_t(a.dv)};
  if (a.tiled) spec.insert(spec.end(), {kTiledGroup, kTile});
  return spec;
}

// Bindings 0-4 of every attention kernel; an absent mask binds q as a placeholder the kernel never reads.
std::vector<Binding> common_bindings(const Attention& a) {
  return {in(a.q), in(a.k), in(a.v), in(a.key_mask.valid() ? a.key_mask : a.q),
          in(a.add_mask.valid() ? a.add_mask : a.q)};
}

// A node over `rows` rows of length `length` (Lq for the forward and dQ, Lk for dK / dV), with `cols` output
// columns per row split into chunks for the per-row kernels.
Node attention_node(const Attention& a, const std::string& op, const std::string& kernel, std::vector<Binding> bindings,
                    int64_t length, int64_t cols, std::vector<uint32_t> extra_spec = {}) {
  int64_t bh = a.batch * a.heads, rows = bh * length;
  int64_t chunks = a.tiled ? 1 : (cols + kChunk - 1) / kChunk;
  if (rows * chunks > std::numeric_limits<uint32_t>::max())
    fail("{}: {} rows x {} column chunks exceed the 32-bit invocation index", op, rows, chunks);
  std::vector<uint32_t> spec = spec_constants(a);
  spec.insert(spec.end(), extra_spec.begin(), extra_spec.end());
  Node n;
  if (a.tiled) {
    n = make_node(op, "attention/" + kernel + "_tiled", std::move(bindings),
                  grid_1d(bh * ((length + kTiledGroup - 1) / kTiledGroup), 1), std::move(spec));
  } else if (a.multirow) {
    // A lane per kMultirowRows rows of one (b, h); constant 5 is WRITE_DS where the kernel has one, 6 is RQ.
    spec.resize(6, 0);
    spec.push_back(kMultirowRows);
    int64_t lanes = bh * ((length + kMultirowRows - 1) / kMultirowRows);
    n = make_node(op, "attention/" + kernel + "_multirow", std::move(bindings), grid_1d(lanes, 64), std::move(spec));
    // q, k and v (and dK / dV's per-query inputs) are read inside the loops: as texels where the device can.
    std::vector<TexelOperand> texels = {{0, 4}, {1, 4}, {2, 4}};
    if (kernel == "backward_key") texels.insert(texels.end(), {{5, 4}, {6, 1}, {7, 1}});
    read_as_texels(graph_of(op.c_str(), {a.q}), n, texels);
  } else {
    n = make_node(op, "attention/" + kernel, std::move(bindings), grid_1d(rows * chunks, 64), std::move(spec));
  }
  AttentionPush p{};
  p.heads = uint32_t(a.heads), p.lq = uint32_t(a.lq), p.lk = uint32_t(a.lk);
  p.rows = uint32_t(rows), p.chunks = uint32_t(chunks), p.scale = a.scale;
  std::copy(std::begin(a.mask_strides), std::end(a.mask_strides), p.mask_strides);
  n.set_push(p);
  return n;
}

// The additive mask seen as [B, H, Lq, Lk] with zero strides along broadcast axes; [B*H, Lq, Lk] is split.
void bind_additive_mask(Attention& a, const Tensor& q, const Tensor& k) {
  const Tensor& mask = a.add_mask;
  require_f32(kOp, mask);
  Shape m = mask.shape();
  if (m.size() == 3 && a.batch > 1 && m[0] == a.batch * a.heads) m = {a.batch, a.heads, m[1], m[2]};
  Shape target = {a.batch, a.heads, a.lq, a.lk};
  bool ok = m.size() <= 4;
  while (ok && m.size() < 4) m.insert(m.begin(), 1);
  for (size_t d = 0; ok && d < 4; ++d) ok = m[d] == target[d] || m[d] == 1;
  if (!ok)
    fail(
        "{}: additive_mask '{}' of shape {} does not broadcast to the scores [B, H, Lq, Lk] = {} of q {} and k {} "
        "(nor is it [B*H, Lq, Lk])",
        kOp, mask.name(), shape_str(mask.shape()), shape_str(target), shape_str(q.shape()), shape_str(k.shape()));
  a.mask_shape4 = m;
  int64_t stride = 1;
  for (size_t d = 4; d-- > 0;) {
    a.mask_strides[d] = m[d] == 1 ? 0 : uint32_t(stride);
    stride *= m[d];
  }
}

// dQ (and each row's delta, and dS when the additive mask wants a gradient) per query row, then dK and dV per
// key row. Second derivatives are not provided: no trainer here needs them.
GradList attention_backward(const Attention& a, Tensor dout) {
  Graph& g = a.q.graph();
  bool mask_grad = a.add_mask.valid() && a.add_mask.requires_grad();
  bool kv_grad = a.k.requires_grad() || a.v.requires_grad();
  std::string op = std::string(kOp) + "_backward";
  Tensor dq = g.temporary(op + ".q", a.q.shape());
  Tensor delta = g.temporary(op + ".delta", {a.batch, a.heads, a.lq});
  Tensor ds = mask_grad ? g.temporary(op + ".score", {a.batch, a.heads, a.lq, a.lk}) : Tensor();
  std::vector<Binding> b = common_bindings(a);
  // Without a mask gradient dS is never written; stat stands in so every binding is a real buffer.
  b.insert(b.end(), {in(a.out), in(dout), in(a.stat), out(dq), out(delta), mask_grad ? out(ds) : in(a.stat)});
  g.dispatch(attention_node(a, op + "_query", "backward_query", std::move(b), a.lq, a.d, {uint32_t(mask_grad)}));

  GradList grads(4);
  if (a.q.requires_grad()) grads[0] = dq;
  if (kv_grad) {
    Tensor dk = g.temporary(op + ".k", a.k.shape());
    Tensor dv = g.temporary(op + ".v", a.v.shape());
    std::vector<Binding> kb = common_bindings(a);
    kb.insert(kb.end(), {in(dout), in(a.stat), in(delta), out(dk), out(dv)});
    g.dispatch(attention_node(a, op + "_key", "backward_key", std::move(kb), a.lk, std::max(a.d, a.dv)));
    if (a.k.requires_grad()) grads[1] = dk;
    if (a.v.requires_grad()) grads[2] = dv;
  }
  if (mask_grad) {
    Tensor gm = sum_to(ds, a.mask_shape4);
    grads[3] = gm.shape() == a.add_mask.shape() ? gm : reshape(gm, a.add_mask.shape());
  }
  return grads;
}

}  // namespace

Tensor scaled_dot_product_attention(Tensor q, Tensor k, Tensor v, AttentionOptions opts) {
  if (!q.valid() || !k.valid() || !v.valid()) fail("{}: q, k and v must all be valid tensors", kOp);
  Graph& g = graph_of(kOp, {q, k, v, opts.key_padding_mask, opts.additive_mask});
  for (const Tensor& t : {q, k, v}) require_f32(kOp, t);
  Shape qs = q.shape(), ks = k.shape(), vs = v.shape();
  if (qs.size() != 4 || ks.size() != 4 || vs.size() != 4)
    fail("{}: q {}, k {} and v {} must all be rank 4, [B, H, L, D]", kOp, shape_str(qs), shape_str(ks), shape_str(vs));
  if (qs[0] != ks[0] || qs[1] != ks[1])
    fail("{}: q {} and k {} differ in batch or heads (axes 0, 1)", kOp, shape_str(qs), shape_str(ks));
  if (qs[3] != ks[3])
    fail("{}: q {} and k {} differ in the head dimension D (axis 3)", kOp, shape_str(qs), shape_str(ks));
  if (vs[0] != ks[0] || vs[1] != ks[1] || vs[2] != ks[2])
    fail("{}: k {} and v {} differ in batch, heads or key length Lk (axes 0-2)", kOp, shape_str(ks), shape_str(vs));
  if (!std::isfinite(opts.scale)) fail("{}: scale must be finite, is {}", kOp, opts.scale);

  Attention a;
  a.q = q, a.k = k, a.v = v;
  a.kind = opts.kind;
  a.batch = qs[0], a.heads = qs[1], a.lq = qs[2], a.lk = ks[2], a.d = qs[3], a.dv = vs[3];
  a.scale = opts.scale != 0.0f ? opts.scale : float(1.0 / std::sqrt(double(a.d)));
  a.key_mask = opts.key_padding_mask;
  if (a.key_mask.valid()) {
    require_f32(kOp, a.key_mask);
    if (a.key_mask.shape() != Shape{a.batch, a.lk})
      fail("{}: key_padding_mask '{}' has shape {}, expected [B, Lk] = [{}, {}] for q {} and k {}", kOp,
           a.key_mask.name(), shape_str(a.key_mask.shape()), a.batch, a.lk, shape_str(qs), shape_str(ks));
  }
  a.add_mask = opts.additive_mask;
  if (a.add_mask.valid()) bind_additive_mask(a, q, k);
  a.tiled = gpu_profile(g) && a.d <= kChunk && a.dv <= kChunk;
  a.multirow = !a.tiled && a.kind == AttentionKind::Softmax && a.d % 8 == 0 && a.dv % 8 == 0 && a.d <= kChunk &&
               a.dv <= kChunk;
  // The per-row kernels load rows as 64-bit-packed blocks (lavapipe has shaderInt64).
  if (!a.tiled && !g.device().profile().int64)
    fail(
        "{}: q {}, v {}: the per-row kernels need shaderInt64, which {} lacks (head dimensions up to {} use the "
        "tiled kernels on the GPU profile)",
        kOp, shape_str(qs), shape_str(vs), g.device().profile().name, kChunk);

  bool sparse = a.kind == AttentionKind::Sparsemax;
  a.out = g.temporary(kOp, {a.batch, a.heads, a.lq, a.dv});
  // The one value per query row the backward needs to recompute the weights.
  a.stat = g.temporary(sparse ? "attention.tau" : "attention.lse", {a.batch, a.heads, a.lq});
  std::vector<Binding> b = common_bindings(a);
  b.insert(b.end(), {out(a.out), out(a.stat)});
  g.dispatch(attention_node(a, kOp, "forward", std::move(b), a.lq, a.dv));
  g.record(kOp, {q, k, v, a.add_mask}, {a.out},
           [a](const GradList& gy) -> GradList { return attention_backward(a, gy[0]); });
  return a.out;
}

MultiheadAttention::MultiheadAttention(Graph& g, const std::string& name, int64_t embed, int64_t heads, bool bias,
                                       AttentionKind kind_)
    : embed_dim(embed), num_heads(heads), kind(kind_) {
  if (embed <= 0 || heads <= 0 || embed % heads != 0)
    fail("MultiheadAttention '{}': embed_dim {} must be a positive multiple of num_heads {}", name, embed, heads);
  // PyTorch's _reset_parameters: xavier_uniform_ over [3E, E] (fan_in E, fan_out 3E), zero biases.
  double bound = std::sqrt(6.0 / double(embed + 3 * embed));
  in_proj_weight = g.parameter(name + ".in_proj_weight", {3 * embed, embed}, Init::uniform(-bound, bound));
  out_proj_weight = g.parameter(name + ".out_proj.weight", {embed, embed}, Init::fan_in_uniform(embed));
  if (bias) {
    in_proj_bias = g.parameter(name + ".in_proj_bias", {3 * embed}, Init::zeros());
    out_proj_bias = g.parameter(name + ".out_proj.bias", {embed}, Init::zeros());
  }
}

MultiheadAttention::MultiheadAttention(int64_t heads, Tensor in_w, Tensor in_b, Tensor out_w, Tensor out_b,
                                       AttentionKind kind_)
    : num_heads(heads),
      kind(kind_),
      in_proj_weight(in_w),
      in_proj_bias(in_b),
      out_proj_weight(out_w),
      out_proj_bias(out_b) {
  if (!in_w.valid() || !out_w.valid()) fail("MultiheadAttention: in_proj_weight and out_proj.weight must be valid");
  embed_dim = in_w.rank() == 2 ? in_w.dim(1) : 0;
  int64_t e = embed_dim;
  if (in_w.shape() != Shape{3 * e, e})
    fail("MultiheadAttention: in_proj_weight '{}' has shape {}, expected [3E, E]", in_w.name(),
         shape_str(in_w.shape()));
  if (out_w.shape() != Shape{e, e})
    fail("MultiheadAttention: out_proj.weight '{}' has shape {}, expected [E, E] = [{}, {}]", out_w.name(),
         shape_str(out_w.shape()), e, e);
  if (in_b.valid() && in_b.shape() != Shape{3 * e})
    fail("MultiheadAttention: in_proj_bias '{}' has shape {}, expected [3E] = [{}]", in_b.name(),
         shape_str(in_b.shape()), 3 * e);
  if (out_b.valid() && out_b.shape() != Shape{e})
    fail("MultiheadAttention: out_proj.bias '{}' has shape {}, expected [E] = [{}]", out_b.name(),
         shape_str(out_b.shape()), e);
  if (heads <= 0 || e % heads != 0)
    fail("MultiheadAttention: embed_dim {} must be a positive multiple of num_heads {}", e, heads);
}

Tensor MultiheadAttention::operator()(Tensor query, Tensor key, Tensor value, Tensor key_padding_mask,
                                      Tensor attn_mask) const {
  const char* op = "multihead_attention";
  if (!query.valid() || !key.valid() || !value.valid()) fail("{}: query, key and value must all be valid", op);
  int64_t e = embed_dim, h = num_heads, dh = e / h;
  Shape qs = query.shape(), ks = key.shape(), vs = value.shape();
  if (qs.size() != 3 || qs[2] != e)
    fail("{}: query has shape {}, expected [B, Lq, E] with E = {}", op, shape_str(qs), e);
  if (ks.size() != 3 || ks[0] != qs[0] || ks[2] != e)
    fail("{}: key {} does not match query {} (expected [B, Lk, E] with E = {})", op, shape_str(ks), shape_str(qs), e);
  if (vs != ks) fail("{}: value {} and key {} differ (both [B, Lk, E])", op, shape_str(vs), shape_str(ks));
  int64_t batch = qs[0], lq = qs[1], lk = ks[1];

  // [B, L, E] -> [B, H, L, Dh]
  auto split_heads = [&](Tensor x, int64_t len) { return permute(reshape(x, {batch, len, h, dh}), {0, 2, 1, 3}); };
  auto part = [&](Tensor t, int64_t index) { return t.valid() ? slice(t, 0, index * e, (index + 1) * e) : Tensor(); };
  Tensor q, k, v;
  if (query == key && key == value) {
    // Self attention: one GEMM against the whole [3E, E] projection, then one permute to [3, B, H, L, Dh];
    // unbind's backward writes the three gradients into one tensor (slices would zero-fill and accumulate).
    Tensor qkv = linear(query, in_proj_weight, in_proj_bias);
    std::vector<Tensor> parts = unbind(permute(reshape(qkv, {batch, lq, 3, h, dh}), {2, 0, 3, 1, 4}), 0);
    q = parts[0], k = parts[1], v = parts[2];
  } else {
    q = split_heads(linear(query, part(in_proj_weight, 0), part(in_proj_bias, 0)), lq);
    k = split_heads(linear(key, part(in_proj_weight, 1), part(in_proj_bias, 1)), lk);
    v = split_heads(linear(value, part(in_proj_weight, 2), part(in_proj_bias, 2)), lk);
  }
  AttentionOptions opts;
  opts.key_padding_mask = key_padding_mask;
  opts.additive_mask = attn_mask;
  opts.kind = kind;
  Tensor o = scaled_dot_product_attention(q, k, v, opts);
  Tensor merged = reshape(permute(o, {0, 2, 1, 3}), {batch, lq, e});
  return linear(merged, out_proj_weight, out_proj_bias);
}

}  // namespace vkp
