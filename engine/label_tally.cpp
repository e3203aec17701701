#include "engine/label_tally.h"

#include <algorithm>

namespace pvdb {

LabelTallies::LabelTallies(const SegmentLabels& labels)
    : labels_(labels), tallies_([&labels] {
        Tally t;
        t.detection_size.assign(labels.num_detections, 0);
        t.detection_mapped.assign(labels.num_detections, 0);
        if (labels.moments) t.detection_moments.assign(labels.num_detections, {});
        return t;
      }) {}

association::Contingency LabelTallies::merge(double voxel_size) {
  // Integer sums (moments hold integer voxel coordinates, exact in double) make the merged table
  // independent of how the work was split.
  const int num_det = labels_.num_detections;
  association::Contingency c;
  c.num_detections = num_det;
  c.detection_size.assign(num_det, 0);
  c.detection_mapped.assign(num_det, 0);
  if (labels_.moments) c.detection_moments.assign(num_det, {});
  std::unordered_map<std::uint64_t, std::int64_t> joint;
  std::unordered_map<std::int32_t, std::int64_t> target, target_labelled;
  std::unordered_map<std::int32_t, association::Moments> target_moments;
  for (auto& t : tallies_) {
    for (int d = 0; d < num_det; ++d) {
      c.detection_size[d] += t.detection_size[d];
      c.detection_mapped[d] += t.detection_mapped[d];
    }
    if (labels_.moments)
      for (int d = 0; d < num_det; ++d) c.detection_moments[d].merge(t.detection_moments[d]);
    for (auto& [key, count] : t.joint) joint[key] += count;
    for (auto& [id, count] : t.target) target[id] += count;
    for (auto& [id, count] : t.target_labelled) target_labelled[id] += count;
    for (auto& [id, m] : t.target_moments) target_moments[id].merge(m);
  }
  for (auto& [key, count] : joint)
    c.targets.push_back(static_cast<std::int32_t>(key & 0xFFFFFFFFu));
  std::sort(c.targets.begin(), c.targets.end());
  c.targets.erase(std::unique(c.targets.begin(), c.targets.end()), c.targets.end());
  c.joint.assign(static_cast<std::size_t>(num_det) * c.targets.size(), 0);
  for (auto& [key, count] : joint) {
    const int d = static_cast<int>(key >> 32);
    const auto id = static_cast<std::int32_t>(key & 0xFFFFFFFFu);
    const auto t = std::lower_bound(c.targets.begin(), c.targets.end(), id) - c.targets.begin();
    c.joint[static_cast<std::size_t>(d) * c.targets.size() + t] = count;
  }
  for (auto id : c.targets) {
    c.target_size.push_back(target[id]);
    c.target_labelled.push_back(target_labelled[id]);
    if (labels_.moments) c.target_moments.push_back(target_moments[id]);
  }
  if (labels_.moments) {
    // Voxel index -> metres.
    auto to_metres = [voxel_size](association::Moments& m) {
      for (auto& s : m.sum) s *= voxel_size;
      for (auto& s : m.sum_outer) s *= voxel_size * voxel_size;
    };
    for (auto& m : c.detection_moments) to_metres(m);
    for (auto& m : c.target_moments) to_metres(m);
  }
  return c;
}

}  // namespace pvdb
