#include "grids/marching_cubes_table.h"

namespace pvdb::marching_cubes {

namespace {

std::array<Edge, 12> make_edges() {
  std::array<Edge, 12> e{};
  for (int axis = 0; axis < 3; ++axis) {
    int k = 0;
    for (int c = 0; c < 8; ++c) {
      if (c & (1 << axis)) continue;
      e[axis * 4 + k++] = Edge{c, axis};
    }
  }
  return e;
}

int edge_between(const std::array<Edge, 12>& edges, int a, int b) {
  const int lower = a < b ? a : b;
  const int axis = (a ^ b) == 1 ? 0 : (a ^ b) == 2 ? 1 : 2;
  for (int i = 0; i < 12; ++i)
    if (edges[i].corner == lower && edges[i].axis == axis) return i;
  return -1;
}

// The 4 corners of face (axis, side) in counter-clockwise order seen from outside the cube.
std::array<int, 4> face_corners(int axis, int side) {
  const int b = (axis + 1) % 3, c = (axis + 2) % 3;
  const int base = side << axis;
  std::array<int, 4> ring{base, base | (1 << b), base | (1 << b) | (1 << c), base | (1 << c)};
  if (side == 0) std::swap(ring[1], ring[3]);
  return ring;
}

std::array<std::vector<std::array<std::uint8_t, 3>>, 256> make_triangles() {
  const auto edges = make_edges();
  std::array<std::vector<std::array<std::uint8_t, 3>>, 256> table;
  for (int cube = 1; cube < 255; ++cube) {
    auto inside = [&](int corner) { return (cube >> corner) & 1; };
    std::array<int, 12> next;
    next.fill(-1);
    for (int axis = 0; axis < 3; ++axis) {
      for (int side = 0; side < 2; ++side) {
        const auto ring = face_corners(axis, side);
        for (int i = 0; i < 4; ++i) {
          // A run of inside corners ends at ring[i] when the following corner is outside.
          const int here = ring[i], after = ring[(i + 1) % 4];
          if (!inside(here) || inside(after)) continue;
          int start = i;
          while (inside(ring[(start + 3) % 4])) start = (start + 3) % 4;
          const int before = ring[(start + 3) % 4];
          const int exit_edge = edge_between(edges, here, after);
          const int entry_edge = edge_between(edges, before, ring[start]);
          next[exit_edge] = entry_edge;
        }
      }
    }
    std::array<bool, 12> used{};
    for (int e = 0; e < 12; ++e) {
      if (next[e] < 0 || used[e]) continue;
      std::vector<int> loop;
      for (int cur = e; !used[cur]; cur = next[cur]) {
        used[cur] = true;
        loop.push_back(cur);
      }
      for (std::size_t k = 1; k + 1 < loop.size(); ++k) {
        table[cube].push_back({static_cast<std::uint8_t>(loop[0]),
                               static_cast<std::uint8_t>(loop[k + 1]),
                               static_cast<std::uint8_t>(loop[k])});
      }
    }
  }
  return table;
}

}  // namespace

const std::array<Edge, 12>& edges() {
  static const std::array<Edge, 12> e = make_edges();
  return e;
}

const std::array<std::vector<std::array<std::uint8_t, 3>>, 256>& triangles() {
  static const auto t = make_triangles();
  return t;
}

}  // namespace pvdb::marching_cubes
