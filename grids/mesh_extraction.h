#pragma once
// Marching cubes over the map's allocated leaves, in parallel. A cube is meshed only when all 8
// corners are observed (weight > min_weight), so no faces appear behind surfaces or at the edge
// of observed space. Each sign-changing edge yields one shared vertex (no duplicates); vertices no
// face uses are dropped. Output is identical for any thread count.
#include "grids/map_grids.h"
#include "io/mesh.h"

namespace pvdb {

struct MeshOptions {
  float min_weight = 0.0f;
};

// Vertices in metres; colour interpolated from the color grid (grey without one); instance = the
// id of the edge's corner nearer the surface (or the other corner when that one has none). Labels
// are left empty: the instance table owns classes.
Mesh extract_mesh(const MapGrids& grids, const MeshOptions& options = {});

}  // namespace pvdb
