#include "engine/label_tally.h"

#include <algorithm>
#include <map>

namespace pvdb {

LabelTallies::LabelTallies(const SegmentLabels& labels)
    : labels_(labels), tallies_([&labels] {
        Tally t;
        t.slot_of_instance.assign(labels.is_thing_instance->size(), -1);
        t.detection_size.assign(labels.num_detections, 0);
        t.detection_mapped.assign(labels.num_detections, 0);
        t.detection_mapped_weight.assign(labels.num_detections, 0);
        if (labels.moments) t.detection_moments.assign(labels.num_detections, {});
        return t;
      }) {}

std::int32_t LabelTallies::add_slot(Tally& tally, std::int32_t instance) const {
  const auto slot = static_cast<std::int32_t>(tally.instance_of_slot.size());
  tally.instance_of_slot.push_back(instance);
  tally.target.push_back(0);
  tally.target_labelled.push_back(0);
  tally.target_labelled_weight.push_back(0);
  tally.joint.resize(tally.joint.size() + labels_.num_detections, 0);
  tally.joint_weight.resize(tally.joint_weight.size() + labels_.num_detections, 0);
  if (labels_.moments) tally.target_moments.emplace_back();
  return slot;
}

association::Contingency LabelTallies::merge(double voxel_size) {
  // Integer sums (moments hold integer voxel coordinates, exact in double) make the merged table
  // independent of how the work was split.
  const int num_det = labels_.num_detections;
  association::Contingency c;
  c.num_detections = num_det;
  c.detection_size.assign(num_det, 0);
  c.detection_mapped.assign(num_det, 0);
  c.detection_mapped_weight.assign(num_det, 0);
  if (labels_.moments) c.detection_moments.assign(num_det, {});
  // The columns: thing instances that share a voxel with some detection, sorted by id.
  for (const Tally& t : tallies_)
    for (std::size_t s = 0; s < t.instance_of_slot.size(); ++s) {
      const std::int64_t* row = t.joint.data() + s * num_det;
      if (std::any_of(row, row + num_det, [](std::int64_t n) { return n != 0; }))
        c.targets.push_back(t.instance_of_slot[s]);
    }
  std::sort(c.targets.begin(), c.targets.end());
  c.targets.erase(std::unique(c.targets.begin(), c.targets.end()), c.targets.end());
  const std::size_t num_targets = c.targets.size();
  std::vector<std::int32_t> column(labels_.is_thing_instance->size(), -1);
  for (std::size_t t = 0; t < num_targets; ++t) column[c.targets[t]] = static_cast<std::int32_t>(t);
  c.joint.assign(static_cast<std::size_t>(num_det) * num_targets, 0);
  c.target_size.assign(num_targets, 0);
  c.target_labelled.assign(num_targets, 0);
  c.joint_weight.assign(c.joint.size(), 0);
  c.target_labelled_weight.assign(num_targets, 0);
  if (labels_.moments) c.target_moments.assign(num_targets, {});
  // Visible thing instances that are not columns, by id (for merge evidence).
  std::map<std::int32_t, std::int64_t> untouched_size;
  for (const Tally& t : tallies_) {
    for (int d = 0; d < num_det; ++d) {
      c.detection_size[d] += t.detection_size[d];
      c.detection_mapped[d] += t.detection_mapped[d];
      c.detection_mapped_weight[d] += t.detection_mapped_weight[d];
    }
    if (labels_.moments)
      for (int d = 0; d < num_det; ++d) c.detection_moments[d].merge(t.detection_moments[d]);
    for (std::size_t s = 0; s < t.instance_of_slot.size(); ++s) {
      const std::int32_t col = column[t.instance_of_slot[s]];
      if (col < 0) {
        untouched_size[t.instance_of_slot[s]] += t.target[s];
        continue;
      }
      const std::int64_t* row = t.joint.data() + s * num_det;
      const std::int64_t* weight_row = t.joint_weight.data() + s * num_det;
      for (int d = 0; d < num_det; ++d) {
        c.joint[static_cast<std::size_t>(d) * num_targets + col] += row[d];
        c.joint_weight[static_cast<std::size_t>(d) * num_targets + col] += weight_row[d];
      }
      c.target_size[col] += t.target[s];
      c.target_labelled_weight[col] += t.target_labelled_weight[s];
      c.target_labelled[col] += t.target_labelled[s];
      if (labels_.moments) c.target_moments[col].merge(t.target_moments[s]);
    }
  }
  for (const auto& [id, size] : untouched_size) {
    c.untouched.push_back(id);
    c.untouched_size.push_back(size);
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
