#include "evaluation/transfer.h"

#include <nanoflann.hpp>

#include "io/error.h"
#include "io/ply.h"

namespace pvdb::evaluation {

namespace {
struct PointAdaptor {
  const std::vector<Eigen::Vector3f>& points;
  std::size_t kdtree_get_point_count() const { return points.size(); }
  float kdtree_get_pt(std::size_t i, std::size_t d) const { return points[i][d]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using KdTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointAdaptor>,
                                        PointAdaptor, 3, std::uint32_t>;

// A stable, well-spread colour per instance id (splitmix-style integer hash).
std::array<std::uint8_t, 3> instance_color(std::int32_t id) {
  std::uint64_t h =
      static_cast<std::uint64_t>(static_cast<std::uint32_t>(id)) + 0x9e3779b97f4a7c15ULL;
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ULL;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebULL;
  h ^= h >> 31;
  // channels in 48..255 so no instance looks like the unlabelled grey
  return {static_cast<std::uint8_t>(48 + (h & 0xff) % 208),
          static_cast<std::uint8_t>(48 + ((h >> 8) & 0xff) % 208),
          static_cast<std::uint8_t>(48 + ((h >> 16) & 0xff) % 208)};
}
}  // namespace

LabelledPoints read_labelled_ply(const std::filesystem::path& path) {
  Mesh mesh = read_ply(path);
  if (mesh.instances.empty() || mesh.labels.empty()) {
    throw InputError(path.string(), "PLY lacks the vertex properties instance and label");
  }
  return {std::move(mesh.vertices), std::move(mesh.instances), std::move(mesh.labels)};
}

Transfer transfer_labels(const LabelledPoints& source, const std::vector<Eigen::Vector3f>& targets,
                         float max_distance) {
  Transfer result;
  result.labels.instances.assign(targets.size(), 0);
  result.labels.labels.assign(targets.size(), 0);
  if (source.positions.empty()) {
    result.beyond_max_distance = targets.size();
    return result;
  }
  const PointAdaptor adaptor{source.positions};
  const KdTree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  const float max_squared = max_distance * max_distance;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    std::uint32_t nearest = 0;
    float squared = 0;
    tree.knnSearch(targets[i].data(), 1, &nearest, &squared);
    if (squared > max_squared) {
      ++result.beyond_max_distance;
      continue;
    }
    result.labels.instances[i] = source.instances[nearest];
    result.labels.labels[i] = source.labels[nearest];
  }
  return result;
}

Mesh colored_by_labels(const Mesh& mesh, const PanopticLabels& labels) {
  Mesh out;
  out.vertices = mesh.vertices;
  out.faces = mesh.faces;
  out.instances = labels.instances;
  out.labels = labels.labels;
  out.colors.resize(mesh.vertices.size());
  for (std::size_t i = 0; i < out.colors.size(); ++i) {
    const bool unlabelled = labels.labels[i] == 0 && labels.instances[i] == 0;
    out.colors[i] =
        unlabelled ? std::array<std::uint8_t, 3>{32, 32, 32} : instance_color(labels.instances[i]);
  }
  return out;
}

}  // namespace pvdb::evaluation
