#pragma once
// Marching-cubes case table, derived at start-up from first principles instead of the classic
// hand-written 256x16 table: for each sign pattern of a cube's 8 corners, every face contributes
// directed segments between its sign-changing edges that cut off each run of inside corners
// (so an ambiguous face always separates its inside corners, the same way for both cubes that
// share it, which keeps meshes watertight); the segments close into loops that are triangulated
// as fans. Corner i sits at offset (i & 1, (i >> 1) & 1, (i >> 2) & 1); edge a*4 + k runs along
// axis a from the k-th corner with bit a clear.
#include <array>
#include <cstdint>
#include <vector>

namespace pvdb::marching_cubes {

struct Edge {
  int corner;  // the lower corner (its bit for the edge's axis is 0)
  int axis;    // 0 = x, 1 = y, 2 = z
};

// The 12 cube edges.
const std::array<Edge, 12>& edges();

// For each case (bit i set when corner i is inside, i.e. tsdf < 0), the triangles as triples of
// edge indices, oriented so that normals point from inside to outside.
const std::array<std::vector<std::array<std::uint8_t, 3>>, 256>& triangles();

}  // namespace pvdb::marching_cubes
