#pragma once
// Leaf-cell geometry shared by the two sensor front ends: which leaf (8^3 voxels) holds a point of
// voxel-index space, a 3D DDA over cells of any size, and sortable cell keys. Voxel centres sit at
// integer index coordinates, so cells of size s have their faces at k*s - 0.5. Internal to the
// engine (uses openvdb::Coord).
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <vector>

#include <openvdb/openvdb.h>

namespace pvdb::detail {

constexpr int kLeafDim = 8;
constexpr int kLeafVoxels = 512;

// Leaf cell containing the continuous voxel-index point q.
inline openvdb::Coord leaf_of(const Eigen::Vector3d& q) {
  return openvdb::Coord(static_cast<int>(std::floor((q.x() + 0.5) / kLeafDim)),
                        static_cast<int>(std::floor((q.y() + 0.5) / kLeafDim)),
                        static_cast<int>(std::floor((q.z() + 0.5) / kLeafDim)));
}

inline openvdb::Coord origin_of_cell(const openvdb::Coord& cell) {
  return openvdb::Coord(cell.x() * kLeafDim, cell.y() * kLeafDim, cell.z() * kLeafDim);
}

// Calls visit(cell) for every cell of `size` voxels the segment a->b (voxel-index space) passes
// through, in order (3D DDA; size 1 walks voxels, kLeafDim leaf cells).
template <typename Visit>
void walk_cells(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double size, Visit&& visit) {
  const Eigen::Vector3d pa = (a.array() + 0.5) / size, pb = (b.array() + 0.5) / size;
  openvdb::Coord cell(static_cast<int>(std::floor(pa.x())), static_cast<int>(std::floor(pa.y())),
                      static_cast<int>(std::floor(pa.z())));
  const openvdb::Coord last(static_cast<int>(std::floor(pb.x())),
                            static_cast<int>(std::floor(pb.y())),
                            static_cast<int>(std::floor(pb.z())));
  const Eigen::Vector3d d = pb - pa;
  int step[3];
  double t_max[3], t_delta[3];
  for (int i = 0; i < 3; ++i) {
    step[i] = d[i] > 0 ? 1 : (d[i] < 0 ? -1 : 0);
    if (step[i] == 0) {
      t_max[i] = t_delta[i] = std::numeric_limits<double>::infinity();
    } else {
      const double boundary = step[i] > 0 ? cell[i] + 1.0 : static_cast<double>(cell[i]);
      t_max[i] = (boundary - pa[i]) / d[i];
      t_delta[i] = step[i] / d[i];
    }
  }
  const int max_steps =
      std::abs(last.x() - cell.x()) + std::abs(last.y() - cell.y()) + std::abs(last.z() - cell.z());
  visit(cell);
  for (int s = 0; s < max_steps; ++s) {
    const int axis =
        t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    if (t_max[axis] > 1.0) break;
    cell[axis] += step[axis];
    t_max[axis] += t_delta[axis];
    visit(cell);
  }
}

template <typename Visit>
void walk_leaf_cells(const Eigen::Vector3d& a, const Eigen::Vector3d& b, Visit&& visit) {
  walk_cells(a, b, kLeafDim, visit);
}

// Packs a leaf cell into an integer key that sorts like the cell's (x, y, z).
inline std::uint64_t cell_key(const openvdb::Coord& c) {
  auto part = [](int v) { return static_cast<std::uint64_t>(v + (1 << 20)) & 0x1FFFFF; };
  return (part(c.x()) << 42) | (part(c.y()) << 21) | part(c.z());
}

inline openvdb::Coord cell_of_key(std::uint64_t key) {
  auto part = [](std::uint64_t v) { return static_cast<int>(v & 0x1FFFFF) - (1 << 20); };
  return openvdb::Coord(part(key >> 42), part(key >> 21), part(key));
}

// Collects cells per thread, skipping immediate repeats (neighbouring rays share leaves).
struct CellCollector {
  std::vector<std::uint64_t> keys;
  std::uint64_t recent[4] = {~0ull, ~0ull, ~0ull, ~0ull};
  int next = 0;
  void add(const openvdb::Coord& c) {
    const std::uint64_t key = cell_key(c);
    for (const auto r : recent)
      if (r == key) return;
    recent[next] = key;
    next = (next + 1) & 3;
    keys.push_back(key);
  }
  void sort_unique() {
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  }
};

}  // namespace pvdb::detail
