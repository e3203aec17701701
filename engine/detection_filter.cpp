#include "engine/detection_filter.h"

#include <algorithm>

#include <tbb/parallel_for.h>

#include "association/outliers.h"

namespace pvdb {

std::size_t filter_detection_outliers(const std::vector<LeafSet>& leaves,
                                      SegmentBuffer& voxel_segment, const SegmentLabels& labels,
                                      association::Contingency& table,
                                      const association::OutlierOptions& options,
                                      double voxel_size) {
  using association::OutlierFilter;
  if (options.filter == OutlierFilter::kNone || table.num_detections == 0) return 0;
  // Each detection's voxels, in leaf order (deterministic).
  std::vector<std::vector<std::uint32_t>> members(table.num_detections);
  for (std::size_t i = 0; i < voxel_segment.size(); ++i) {
    const int s = voxel_segment[i];
    if (s < 0) continue;
    const int d = labels.detection_of_segment[s];
    if (d >= 0) members[d].push_back(static_cast<std::uint32_t>(i));
  }
  std::vector<std::vector<char>> keep(table.num_detections);
  std::vector<association::Moments> refit(table.num_detections);
  tbb::parallel_for(0, table.num_detections, [&](int d) {
    std::vector<association::VoxelCoord> coords;
    coords.reserve(members[d].size());
    for (auto i : members[d]) {
      const openvdb::Coord o = leaves[i / 512].tsdf->origin();
      const int n = i % 512;
      coords.push_back({o.x() + (n >> 6), o.y() + ((n >> 3) & 7), o.z() + (n & 7)});
    }
    keep[d] = options.filter == OutlierFilter::kDbscan
                  ? association::dbscan_keep(coords, options.dbscan_min_neighbours, options.dbscan_min_cluster)
                  : association::gaussian_keep(coords, options.gaussian_confidence);
    for (std::size_t k = 0; k < coords.size(); ++k)
      if (keep[d][k]) refit[d].add(coords[k][0] * voxel_size, coords[k][1] * voxel_size, coords[k][2] * voxel_size);
  });
  if (!table.detection_moments.empty()) table.detection_moments = refit;
  std::size_t dropped = 0;
  const bool weights = !table.joint_weight.empty();
  for (int d = 0; d < table.num_detections; ++d) {
    for (std::size_t k = 0; k < members[d].size(); ++k) {
      if (keep[d][k]) continue;
      const std::uint32_t i = members[d][k];
      voxel_segment[i] = -1;
      --table.detection_size[d];
      const LeafSet& leaf = leaves[i / 512];
      const std::int32_t current = leaf.instance->buffer().data()[i % 512];
      const std::int64_t units =
          weights ? association::vote_weight_units(leaf.instance_weight->buffer().data()[i % 512],
                                                   labels.weight_cap)
                  : 0;
      if (current != 0 && !table.detection_mapped.empty()) {
        --table.detection_mapped[d];
        if (weights) table.detection_mapped_weight[d] -= units;
      }
      const auto t = std::lower_bound(table.targets.begin(), table.targets.end(), current);
      if (t != table.targets.end() && *t == current) {
        const std::size_t cell =
            static_cast<std::size_t>(d) * table.targets.size() + (t - table.targets.begin());
        --table.joint[cell];
        if (weights) table.joint_weight[cell] -= units;
      }
      ++dropped;
    }
  }
  return dropped;
}

}  // namespace pvdb
