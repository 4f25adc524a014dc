// Edge pixels: those with a neighbour (left, right, up, down) that shows another triangle, the only ones the
// antialiasing and its gradient have pair work for. Needs the Keys buffer ((id, depth bits) per pixel).
#ifndef VKPOSE_RENDER_EDGE_PIXELS_GLSL
#define VKPOSE_RENDER_EDGE_PIXELS_GLSL

// Whether pixel x (row, column) of `image` is one.
bool on_an_edge(uint image, uint hw, uint x, uint row, uint column) {
  uint id = keys[image * hw + x].x;
  bool edge = false;
  if (column > 0u) edge = edge || keys[image * hw + x - 1u].x != id;
  if (column + 1u < pc.width) edge = edge || keys[image * hw + x + 1u].x != id;
  if (row > 0u) edge = edge || keys[image * hw + x - pc.width].x != id;
  if (row + 1u < pc.height) edge = edge || keys[image * hw + x + pc.width].x != id;
  return edge;
}

#endif
