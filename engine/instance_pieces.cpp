#include "engine/instance_pieces.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <map>
#include <stdexcept>
#include <unordered_map>

#include "engine/leaf_cells.h"

namespace pvdb {

namespace {

// A voxel holding a flagged id.
struct VoxelKey {
  std::int32_t id;
  openvdb::Coord ijk;
  bool operator==(const VoxelKey& o) const { return id == o.id && ijk == o.ijk; }
};
struct VoxelKeyHash {
  std::size_t operator()(const VoxelKey& k) const {
    std::uint64_t h = static_cast<std::uint32_t>(k.id);
    for (int a = 0; a < 3; ++a)
      h = h * 0x9E3779B97F4A7C15ull + static_cast<std::uint32_t>(k.ijk[a]);
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

// Union-find over voxels, each set's root its lowest index (the voxel met first).
std::size_t root_of(std::vector<std::size_t>& parent, std::size_t x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

std::vector<std::int64_t> segment_contacts(const std::vector<LeafSet>& leaves,
                                           const SegmentBuffer& voxel_segment,
                                           const LabelledMasks& labelled,
                                           const std::vector<std::pair<int, int>>& pairs) {
  using detail::kLeafDim;
  using detail::kLeafVoxels;
  std::vector<std::int64_t> contacts(pairs.size(), 0);
  if (pairs.empty()) return contacts;
  // Per segment: the pairs it leads, with the segment it must touch.
  int last = -1;
  for (const auto& [a, b] : pairs) last = std::max(last, a);
  std::vector<std::vector<std::pair<std::size_t, int>>> wanted(static_cast<std::size_t>(last + 1));
  for (std::size_t p = 0; p < pairs.size(); ++p)
    if (pairs[p].first >= 0) wanted[pairs[p].first].push_back({p, pairs[p].second});
  std::unordered_map<std::uint64_t, std::size_t> leaf_at;  // cell_key of a leaf -> index
  auto key = [](const openvdb::Coord& origin) {
    return detail::cell_key(
        openvdb::Coord(origin.x() / kLeafDim, origin.y() / kLeafDim, origin.z() / kLeafDim));
  };
  for (std::size_t li = 0; li < leaves.size(); ++li)
    leaf_at.emplace(key(leaves[li].tsdf->origin()), li);
  auto segment_of = [&](std::size_t li, int n) {
    const bool shown = (labelled[li * kMaskWords + (n >> 6)] >> (n & 63)) & 1;
    return shown ? voxel_segment[li * kLeafVoxels + n] : -1;
  };
  tbb::enumerable_thread_specific<std::vector<std::int64_t>> local(pairs.size(), 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    std::vector<std::int64_t>& counts = local.local();
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const openvdb::Coord o = leaves[li].tsdf->origin();
      for (int word = 0; word < kMaskWords; ++word)
        for (std::uint64_t bits = labelled[li * kMaskWords + word]; bits; bits &= bits - 1) {
          const int n = (word << 6) | __builtin_ctzll(bits);
          const int s = voxel_segment[li * kLeafVoxels + n];
          if (s < 0 || s > last || wanted[s].empty()) continue;
          const int x = n >> 6, y = (n >> 3) & 7, z = n & 7;
          for (int axis = 0; axis < 3; ++axis)
            for (int step : {-1, 1}) {
              int c[3] = {x, y, z};
              c[axis] += step;
              std::size_t lj = li;
              if (c[axis] < 0 || c[axis] >= kLeafDim) {
                openvdb::Coord q = o;
                q[axis] += step * kLeafDim;
                const auto found = leaf_at.find(key(q));
                if (found == leaf_at.end()) continue;
                lj = found->second;
                c[axis] &= kLeafDim - 1;
              }
              const int other = segment_of(lj, (c[0] << 6) | (c[1] << 3) | c[2]);
              for (const auto& [p, b] : wanted[s]) counts[p] += other == b;
            }
        }
    }
  });
  for (const std::vector<std::int64_t>& counts : local)
    for (std::size_t p = 0; p < pairs.size(); ++p) contacts[p] += counts[p];
  return contacts;
}

std::vector<SplitPiece> split_disconnected_instances(
    MapGrids& grids, const std::vector<char>& of, double min_share,
    const std::function<std::int32_t(std::int32_t)>& new_id) {
  if (!(min_share > 0 && min_share <= 1))
    throw std::invalid_argument("split share must be in (0, 1]");
  const auto flagged = [&of](std::int32_t id) {
    return id > 0 && static_cast<std::size_t>(id) < of.size() && of[id];
  };
  // The flagged voxels in tree order.
  std::unordered_map<VoxelKey, std::size_t, VoxelKeyHash> index;
  std::vector<VoxelKey> voxels;
  for (auto leaf = grids.instance->tree().cbeginLeaf(); leaf; ++leaf)
    for (auto v = leaf->cbeginValueOn(); v; ++v)
      if (flagged(*v)) {
        index.emplace(VoxelKey{*v, v.getCoord()}, voxels.size());
        voxels.push_back({*v, v.getCoord()});
      }
  // Neighbours holding one id join (each voxel looks at the 13 of its 26 neighbours ahead of it).
  std::vector<std::size_t> parent(voxels.size());
  for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = i;
  for (std::size_t i = 0; i < voxels.size(); ++i)
    for (int dx = 0; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          if (dx == 0 && (dy < 0 || (dy == 0 && dz <= 0))) continue;
          const auto it = index.find({voxels[i].id, voxels[i].ijk.offsetBy(dx, dy, dz)});
          if (it == index.end()) continue;
          const std::size_t a = root_of(parent, i), b = root_of(parent, it->second);
          if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
  // Voxels per piece, per id; roots ascend in the order pieces are met.
  std::map<std::int32_t, std::map<std::size_t, std::int64_t>> pieces;
  for (std::size_t i = 0; i < voxels.size(); ++i) ++pieces[voxels[i].id][root_of(parent, i)];
  std::vector<SplitPiece> moved;
  std::unordered_map<std::size_t, std::size_t> moved_root;  // root -> index in `moved`
  for (const auto& [id, roots] : pieces) {
    if (roots.size() < 2) continue;
    std::vector<std::pair<std::int64_t, std::size_t>> by_size;  // (-voxels, root)
    std::int64_t total = 0;
    for (const auto& [root, count] : roots) by_size.push_back({-count, root}), total += count;
    std::sort(by_size.begin(), by_size.end());
    for (std::size_t k = 1; k < by_size.size(); ++k) {
      const std::int64_t count = -by_size[k].first;
      if (static_cast<double>(count) < min_share * static_cast<double>(total)) break;
      moved_root.emplace(by_size[k].second, moved.size());
      moved.push_back({id, new_id(id), count, openvdb::CoordBBox()});
    }
  }
  if (moved.empty()) return moved;
  auto accessor = grids.instance->getAccessor();
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const auto it = moved_root.find(root_of(parent, i));
    if (it == moved_root.end()) continue;
    SplitPiece& piece = moved[it->second];
    accessor.setValueOnly(voxels[i].ijk, piece.into);
    piece.origins.expand(voxels[i].ijk & ~(detail::kLeafDim - 1));
  }
  return moved;
}

}  // namespace pvdb
