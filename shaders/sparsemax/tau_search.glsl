// Sort-free search for the sparsemax threshold, shared by the sparsemax and sparsemax-attention kernels.
// For a row x shifted so that max(x) = 0, tau solves F(tau) = sum_i max(x_i - tau, 0) = 1 and lies in [-1, 0)
// (F(-1) >= 1 from the maximum alone, F(0) = 0). F decreases, so a bracket [lo, hi) with F(lo) >= 1 > F(hi)
// narrows by evaluating F at SPARSEMAX_SECTIONS evenly spaced candidates per pass over the row (one pass
// shrinks it 16x where bisection would halve it). Then Michelot's iteration tau <- (sum_{x > tau} x - 1) /
// |{x > tau}|, started at lo, climbs monotonically to the exact tau (see sparsemax_michelot_step).
#ifndef VKPOSE_SPARSEMAX_TAU_SEARCH_GLSL
#define VKPOSE_SPARSEMAX_TAU_SEARCH_GLSL
#define SPARSEMAX_SECTIONS 16
#define SPARSEMAX_SECTION_PASSES 2

struct TauBracket {
  float lo, hi, step;  // candidates lo + k * step, k < SPARSEMAX_SECTIONS
  float f_lo, n_lo;    // F(lo) and |{x > lo}| from the last finished pass
  float f[SPARSEMAX_SECTIONS];  // F at each candidate, accumulated over the current pass
  float n[SPARSEMAX_SECTIONS];  // support size at each candidate
};

void tau_pass_begin(inout TauBracket t) {
  t.step = (t.hi - t.lo) / float(SPARSEMAX_SECTIONS);
  for (int c = 0; c < SPARSEMAX_SECTIONS; ++c) {
    t.f[c] = 0.0;
    t.n[c] = 0.0;
  }
}

TauBracket tau_bracket() {
  TauBracket t;
  t.lo = -1.0;
  t.hi = 0.0;
  t.f_lo = 1.0;
  t.n_lo = 1.0;
  tau_pass_begin(t);
  return t;
}

// One element of the row (x = value - row max).
void tau_pass_add(inout TauBracket t, float x) {
  if (x <= t.lo) return;  // below every candidate
  for (int c = 0; c < SPARSEMAX_SECTIONS; ++c) {
    float d = x - (t.lo + float(c) * t.step);
    if (d > 0.0) {
      t.f[c] += d;
      t.n[c] += 1.0;
    }
  }
}

// Keeps the largest candidate with F >= 1 as the new lo. Candidate 0 is lo itself, kept even when rounding
// puts its recomputed F a hair under 1, so the bracket never leaves [-1, 0).
void tau_pass_end(inout TauBracket t) {
  int best = 0;
  for (int c = 1; c < SPARSEMAX_SECTIONS; ++c)
    if (t.f[c] >= 1.0) best = c;
  float new_lo = t.lo + float(best) * t.step;
  if (best + 1 < SPARSEMAX_SECTIONS) t.hi = t.lo + float(best + 1) * t.step;
  t.lo = new_lo;
  t.f_lo = t.f[best];
  t.n_lo = t.n[best];
}

// The first Michelot iterate from lo: (sum_{x > lo} x - 1) / |{x > lo}| = lo + (F(lo) - 1) / |{x > lo}|.
float tau_start(TauBracket t) { return t.lo + (t.f_lo - 1.0) / max(t.n_lo, 1.0); }

// Michelot's step from tau, given F(tau) and the support size n at tau: the next iterate. The iterates never
// exceed the true tau (each support is a superset of the true one) and never decrease, so the support only
// shrinks; when a pass finds the same support size as the previous one, tau is the exact fixed point.
float sparsemax_michelot_step(float tau, float f, float n) { return tau + (f - 1.0) / n; }
#endif
