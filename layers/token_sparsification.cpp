#include "layers/token_sparsification.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "layers/ops/eltwise.h"
#include "layers/ops/op_support.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

struct TopKPush {
  uint32_t n, s, k;
};
struct RowsPush {
  uint32_t rows, c;
};

uint32_t gate_of(ScoreGradient mode) { return mode == ScoreGradient::SigmoidGate ? 1u : 0u; }

void require_u32(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > uint64_t(std::numeric_limits<int32_t>::max()))
    fail("{}: '{}' of shape {} is too large for 32-bit indexing", op, t.name(), shape_str(t.shape()));
}

// [N, S, rest...] -> [N S, rest...] and back with K rows.
Shape rows_shape(const Shape& s) {
  Shape r(s.begin() + 1, s.end());
  r[0] = s[0] * s[1];
  return r;
}

}  // namespace

TokenSelection select_top_tokens(Tensor scores, int64_t k) {
  Graph& g = graph_of("select_top_tokens", {scores});
  require_f32("select_top_tokens", scores);
  if (scores.rank() != 2)
    fail("select_top_tokens: scores '{}' must be [N, S], is {}", scores.name(), shape_str(scores.shape()));
  require_u32("select_top_tokens", scores);
  TokenSelection sel;
  sel.n = scores.dim(0);
  sel.s = scores.dim(1);
  sel.k = k;
  if (k < 1 || k > sel.s)
    fail("select_top_tokens: k = {} must be in [1, {}] for scores '{}' of shape {}", k, sel.s, scores.name(),
         shape_str(scores.shape()));
  if (sel.n > 65535) fail("select_top_tokens: batch {} of '{}' exceeds 65535", sel.n, scores.name());
  sel.index = g.temporary("token_index", {sel.n * k}, DType::I32);
  sel.inverse = g.temporary("token_inverse", {sel.n * sel.s}, DType::I32);
  Node node = make_node("select_top_tokens", "token_sparsification/topk_rows",
                        {in(scores), out(sel.index), out(sel.inverse)},
                        {uint32_t((sel.s + 63) / 64), uint32_t(sel.n), 1});
  node.set_push(TopKPush{uint32_t(sel.n), uint32_t(sel.s), uint32_t(k)});
  g.dispatch(std::move(node));
  return sel;
}

Tensor gather_tokens(Tensor x, const TokenSelection& sel) {
  graph_of("gather_tokens", {x, sel.index});
  if (x.rank() < 2 || x.dim(0) != sel.n || x.dim(1) != sel.s)
    fail("gather_tokens: '{}' of shape {} must be [{}, {}, ...]", x.name(), shape_str(x.shape()), sel.n, sel.s);
  Shape s = x.shape();
  if (s.size() == 2) s.push_back(1);
  Tensor rows = reshape(x, rows_shape(s));
  Tensor picked = index_select(rows, 0, sel.index);
  Shape out = x.shape();
  out[1] = sel.k;
  return reshape(picked, out);
}

Tensor merge_tokens(Tensor x, Tensor updated, Tensor scores, const TokenSelection& sel, ScoreGradient mode) {
  const char* op = "merge_tokens";
  Graph& g = graph_of(op, {x, updated, scores, sel.index});
  require_f32(op, x);
  require_f32(op, updated);
  require_f32(op, scores);
  if (x.rank() != 3 || x.dim(0) != sel.n || x.dim(1) != sel.s)
    fail("{}: tokens '{}' of shape {} must be [{}, {}, C]", op, x.name(), shape_str(x.shape()), sel.n, sel.s);
  const int64_t c = x.dim(2);
  if (updated.shape() != Shape{sel.n, sel.k, c})
    fail("{}: updated tokens '{}' of shape {} must be [{}, {}, {}]", op, updated.name(), shape_str(updated.shape()),
         sel.n, sel.k, c);
  if (scores.shape() != Shape{sel.n, sel.s})
    fail("{}: scores '{}' of shape {} must be [{}, {}]", op, scores.name(), shape_str(scores.shape()), sel.n, sel.s);
  require_u32(op, x);
  const uint32_t gate = gate_of(mode);
  const uint32_t rows = uint32_t(sel.n * sel.s), m = uint32_t(sel.n * sel.k);
  Tensor y = g.temporary(op, x.shape());
  Node node = make_node(op, "token_sparsification/merge", {in(x), in(updated), in(scores), in(sel.inverse), out(y)},
                        grid_1d(y.numel(), 256), {gate});
  node.set_push(RowsPush{rows, uint32_t(c)});
  g.dispatch(std::move(node));
  TokenSelection s = sel;
  g.record(op, {x, updated, scores}, {y}, [x, updated, scores, s, mode, gate, rows, m, c](const GradList& gy) {
    Graph& graph = x.graph();
    GradList grads(3);
    if (!gy[0].valid()) return grads;
    if (x.requires_grad()) {
      Tensor gx = graph.temporary("merge_tokens_backward_x", x.shape());
      Node n = make_node("merge_tokens_backward", "token_sparsification/merge_backward_x",
                         {in(gy[0]), in(scores), in(s.inverse), out(gx)}, grid_1d(gx.numel(), 256), {gate});
      n.set_push(RowsPush{rows, uint32_t(c)});
      graph.dispatch(std::move(n));
      grads[0] = gx;
    }
    if (updated.requires_grad()) {
      Tensor gu = graph.temporary("merge_tokens_backward_update", updated.shape());
      Node n = make_node("merge_tokens_backward", "token_sparsification/merge_backward_update",
                         {in(gy[0]), in(scores), in(s.index), out(gu)}, grid_1d(gu.numel(), 256), {gate});
      n.set_push(RowsPush{m, uint32_t(c)});
      graph.dispatch(std::move(n));
      grads[1] = gu;
    }
    if (scores.requires_grad() && mode != ScoreGradient::None) {
      Tensor gs = graph.temporary("merge_tokens_backward_score", scores.shape());
      Node n = make_node("merge_tokens_backward", "token_sparsification/merge_backward_score",
                         {in(gy[0]), in(x), in(updated), in(scores), in(s.inverse), out(gs)}, grid_1d(rows, 64));
      n.set_push(RowsPush{rows, uint32_t(c)});
      graph.dispatch(std::move(n));
      grads[2] = gs;
    }
    return grads;
  });
  return y;
}

TokenSparsification::TokenSparsification(Graph& g, const std::string& name, TokenSparsificationConfig cfg)
    : config(cfg),
      score_hidden(g, name + ".score.0", cfg.d_model, cfg.hidden > 0 ? cfg.hidden : cfg.d_model),
      score_out(g, name + ".score.2", cfg.hidden > 0 ? cfg.hidden : cfg.d_model, 1) {
  if (!(cfg.keep_ratio > 0.0 && cfg.keep_ratio <= 1.0))
    fail("TokenSparsification '{}': keep_ratio {} must be in (0, 1]", name, cfg.keep_ratio);
}

Tensor TokenSparsification::scores(Tensor x) const {
  Tensor h = score_hidden(x, Activation::ReLU);
  Tensor s = score_out(h);
  return reshape(s, {x.dim(0), x.dim(1)});
}

int64_t TokenSparsification::kept(int64_t s) const {
  // The small epsilon keeps 0.4 * 10 at 4 despite binary rounding.
  int64_t k = int64_t(std::floor(config.keep_ratio * double(s) + 1e-9));
  return std::clamp<int64_t>(k, 1, s);
}

Tensor TokenSparsification::operator()(Tensor x, const std::vector<Tensor>& side, const SparseLayerFn& layer) const {
  graph_of("TokenSparsification", {x});
  if (x.rank() != 3 || x.dim(2) != config.d_model)
    fail("TokenSparsification: tokens '{}' of shape {} must be [N, S, {}]", x.name(), shape_str(x.shape()),
         config.d_model);
  Tensor s = scores(x);
  TokenSelection sel = select_top_tokens(s, kept(x.dim(1)));
  SelectedTokens picked;
  picked.tokens = gather_tokens(x, sel);
  for (const Tensor& t : side) picked.side.push_back(gather_tokens(t, sel));
  picked.selection = sel;
  picked.full = x;
  Tensor u = layer(picked);
  if (!u.valid() || u.shape() != picked.tokens.shape())
    fail("TokenSparsification: the encoder layer returned {} for kept tokens of shape {}",
         u.valid() ? shape_str(u.shape()) : std::string("an invalid tensor"), shape_str(picked.tokens.shape()));
  return merge_tokens(x, u, s, sel, config.score_gradient);
}

EncoderCrossLayer::EncoderCrossLayer(Graph& g, const std::string& name, int64_t d_model, CrossLayerFusion f)
    : fusion(f) {
  if (f == CrossLayerFusion::ConcatLinear) proj.emplace(g, name, 2 * d_model, d_model);
}

Tensor EncoderCrossLayer::operator()(Tensor a_i, Tensor a_i2) const {
  graph_of("EncoderCrossLayer", {a_i, a_i2});
  if (a_i.shape() != a_i2.shape())
    fail("EncoderCrossLayer: '{}' of shape {} and '{}' of shape {} must match", a_i.name(), shape_str(a_i.shape()),
         a_i2.name(), shape_str(a_i2.shape()));
  if (fusion == CrossLayerFusion::Sum) return add(a_i, a_i2);
  return (*proj)(concat({a_i, a_i2}, -1));
}

std::vector<Tensor> encoder_stack_with_ecn(Tensor x0, const std::vector<std::function<Tensor(Tensor)>>& layers,
                                           const std::vector<const EncoderCrossLayer*>& fuse) {
  const size_t count = layers.size();
  if (!fuse.empty() && fuse.size() != (count > 2 ? count - 2 : 0))
    fail("encoder_stack_with_ecn: {} fusions for {} encoders; need one per encoder from the third ({})", fuse.size(),
         count, count > 2 ? count - 2 : 0);
  std::vector<Tensor> a = {x0};  // a[l] = output of encoder l, a[0] = the input
  for (size_t l = 1; l <= count; ++l) {
    Tensor input = (l >= 3 && !fuse.empty()) ? (*fuse[l - 3])(a[l - 3], a[l - 1]) : a[l - 1];
    a.push_back(layers[l - 1](input));
  }
  return {a.begin() + 1, a.end()};
}

}  // namespace vkp
