#include "grids/mesh_extraction.h"

#include <algorithm>
#include <unordered_map>

#include <tbb/parallel_for.h>

#include "grids/marching_cubes_table.h"

namespace pvdb {

namespace {

using openvdb::Coord;

std::uint64_t leaf_key(const Coord& voxel) {
  auto part = [](int v) { return static_cast<std::uint64_t>((v >> 3) & 0x1FFFFF); };
  return (part(voxel.x()) << 42) | (part(voxel.y()) << 21) | part(voxel.z());
}

int local_offset(const Coord& v) { return ((v.x() & 7) << 6) | ((v.y() & 7) << 3) | (v.z() & 7); }

struct LeafVertices {
  std::vector<std::uint16_t> keys;  // local voxel offset * 3 + axis, ascending
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::array<std::uint8_t, 3>> colors;
  std::vector<std::int32_t> instances;
  std::vector<std::array<std::uint32_t, 3>> triangles;  // global vertex ids (before compaction)
};

const Coord kAxis[3] = {Coord(1, 0, 0), Coord(0, 1, 0), Coord(0, 0, 1)};

}  // namespace

Mesh extract_mesh(const MapGrids& grids, const MeshOptions& options) {
  std::vector<const openvdb::FloatTree::LeafNodeType*> leaves;
  for (auto it = grids.tsdf->tree().cbeginLeaf(); it; ++it) leaves.push_back(it.getLeaf());
  std::sort(leaves.begin(), leaves.end(),
            [](auto* a, auto* b) { return a->origin() < b->origin(); });
  std::unordered_map<std::uint64_t, int> leaf_index;
  leaf_index.reserve(leaves.size() * 2);
  for (std::size_t i = 0; i < leaves.size(); ++i) leaf_index[leaf_key(leaves[i]->origin())] = i;

  const float vs = static_cast<float>(grids.settings.voxel_size);
  const float min_weight = options.min_weight;
  std::vector<LeafVertices> out(leaves.size());

  // Pass A: one vertex per observed, sign-changing edge, owned by the edge's lower voxel.
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    auto tsdf = grids.tsdf->getConstAccessor();
    auto weight = grids.weight->getConstAccessor();
    auto instance = grids.instance->getConstAccessor();
    std::unique_ptr<openvdb::Vec3SGrid::ConstAccessor> color;
    if (grids.color) color = std::make_unique<openvdb::Vec3SGrid::ConstAccessor>(grids.color->getConstAccessor());
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      LeafVertices& lv = out[li];
      for (auto v = leaves[li]->cbeginValueOn(); v; ++v) {
        const Coord a = v.getCoord();
        if (!(weight.getValue(a) > min_weight)) continue;
        const float fa = *v;
        for (int axis = 0; axis < 3; ++axis) {
          const Coord b = a + kAxis[axis];
          if (!(weight.getValue(b) > min_weight)) continue;
          const float fb = tsdf.getValue(b);
          if ((fa < 0) == (fb < 0)) continue;
          const float t = fa / (fa - fb);
          lv.keys.push_back(static_cast<std::uint16_t>(local_offset(a) * 3 + axis));
          Eigen::Vector3f p(a.x(), a.y(), a.z());
          p[axis] += t;
          lv.positions.push_back(p * vs);
          if (color) {
            const openvdb::Vec3s ca = color->getValue(a), cb = color->getValue(b);
            std::array<std::uint8_t, 3> c;
            for (int k = 0; k < 3; ++k)
              c[k] = static_cast<std::uint8_t>(std::clamp(ca[k] + t * (cb[k] - ca[k]), 0.0f, 255.0f) + 0.5f);
            lv.colors.push_back(c);
          } else {
            lv.colors.push_back({200, 200, 200});
          }
          const std::int32_t ia = instance.getValue(a), ib = instance.getValue(b);
          const bool a_nearer = t <= 0.5f;
          std::int32_t id = a_nearer ? ia : ib;
          if (id == 0) id = a_nearer ? ib : ia;
          lv.instances.push_back(id);
        }
      }
    }
  });

  std::vector<std::uint32_t> first_vertex(leaves.size() + 1, 0);
  for (std::size_t i = 0; i < leaves.size(); ++i)
    first_vertex[i + 1] = first_vertex[i] + static_cast<std::uint32_t>(out[i].keys.size());

  // Pass B: triangles of every fully observed cube whose minimum corner lies in the leaf.
  const auto& edges = marching_cubes::edges();
  const auto& table = marching_cubes::triangles();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    auto tsdf = grids.tsdf->getConstAccessor();
    auto weight = grids.weight->getConstAccessor();
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      for (auto v = leaves[li]->cbeginValueOn(); v; ++v) {
        const Coord base = v.getCoord();
        int cube = 0;
        bool observed = true;
        for (int c = 0; c < 8 && observed; ++c) {
          const Coord p = base + Coord(c & 1, (c >> 1) & 1, (c >> 2) & 1);
          observed = weight.getValue(p) > min_weight;
          if (tsdf.getValue(p) < 0) cube |= 1 << c;
        }
        if (!observed || cube == 0 || cube == 255) continue;
        std::array<std::uint32_t, 12> vertex_of_edge;
        std::uint16_t needed = 0;
        for (const auto& tri : table[cube])
          for (auto e : tri) needed |= 1 << e;
        for (int e = 0; e < 12; ++e) {
          if (!(needed & (1 << e))) continue;
          const int c = edges[e].corner;
          const Coord owner = base + Coord(c & 1, (c >> 1) & 1, (c >> 2) & 1);
          const int owner_leaf = leaf_index.at(leaf_key(owner));
          const auto& keys = out[owner_leaf].keys;
          const std::uint16_t key = static_cast<std::uint16_t>(local_offset(owner) * 3 + edges[e].axis);
          const auto it = std::lower_bound(keys.begin(), keys.end(), key);
          vertex_of_edge[e] = first_vertex[owner_leaf] + static_cast<std::uint32_t>(it - keys.begin());
        }
        for (const auto& tri : table[cube]) {
          out[li].triangles.push_back(
              {vertex_of_edge[tri[0]], vertex_of_edge[tri[1]], vertex_of_edge[tri[2]]});
        }
      }
    }
  });

  // Compaction: keep only vertices some face uses, in their original order.
  const std::uint32_t total = first_vertex.back();
  std::vector<std::int32_t> remap(total, -1);
  for (const auto& lv : out)
    for (const auto& t : lv.triangles)
      for (auto id : t) remap[id] = 0;
  Mesh mesh;
  std::int32_t next = 0;
  for (std::size_t li = 0; li < out.size(); ++li) {
    for (std::size_t k = 0; k < out[li].keys.size(); ++k) {
      const std::uint32_t id = first_vertex[li] + static_cast<std::uint32_t>(k);
      if (remap[id] < 0) continue;
      remap[id] = next++;
      mesh.vertices.push_back(out[li].positions[k]);
      mesh.colors.push_back(out[li].colors[k]);
      mesh.instances.push_back(out[li].instances[k]);
    }
  }
  for (const auto& lv : out)
    for (const auto& t : lv.triangles) mesh.faces.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
  return mesh;
}

}  // namespace pvdb
