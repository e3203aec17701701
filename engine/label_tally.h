#pragma once
// Pass 1's association tallies, shared by the two sensor front ends. For every voxel visible near
// the observed surface, a front end records the segment its pixel or point shows and the voxel's
// current instance; the per-thread tallies merge into the frame's Contingency with integer sums,
// so the table is the same however the work was split. Internal to the engine.
#include <cstdint>
#include <unordered_map>
#include <vector>

#include <tbb/enumerable_thread_specific.h>

#include "association/contingency.h"

namespace pvdb {

// What the tallies need to know of a frame's segments.
struct SegmentLabels {
  std::vector<int> detection_of_segment;  // segment -> detection row, -1 for stuff/void/ignored
  int num_detections = 0;
  const std::vector<char>* is_thing_instance = nullptr;  // indexed by instance id
  bool moments = false;  // accumulate voxel-set moments (Bhattacharyya)
};

class LabelTallies {
 public:
  struct Tally {
    std::unordered_map<std::uint64_t, std::int64_t> joint;  // (detection, instance) -> voxels
    std::unordered_map<std::int32_t, std::int64_t> target;  // thing instance -> visible voxels
    std::unordered_map<std::int32_t, std::int64_t> target_labelled;  // ... seen labelled
    std::vector<std::int64_t> detection_size;
    std::vector<std::int64_t> detection_mapped;  // detection voxels already carrying an instance
    std::vector<association::Moments> detection_moments;
    std::unordered_map<std::int32_t, association::Moments> target_moments;
  };

  explicit LabelTallies(const SegmentLabels& labels);

  Tally& local() { return tallies_.local(); }

  // One visible voxel at index (x, y, z), currently of instance `current`, seen showing
  // `segment` (-1 = void).
  void record(Tally& tally, int x, int y, int z, std::int32_t current, int segment) const {
    const std::vector<char>& thing = *labels_.is_thing_instance;
    const bool current_is_thing =
        current > 0 && current < static_cast<std::int32_t>(thing.size()) && thing[current];
    if (current_is_thing) {
      ++tally.target[current];
      if (segment >= 0) ++tally.target_labelled[current];
      if (labels_.moments) tally.target_moments[current].add(x, y, z);
    }
    const int det = segment >= 0 ? labels_.detection_of_segment[segment] : -1;
    if (det < 0) return;
    ++tally.detection_size[det];
    if (current != 0) ++tally.detection_mapped[det];
    if (labels_.moments) tally.detection_moments[det].add(x, y, z);
    if (current_is_thing) ++tally.joint[pair_key(det, current)];
  }

  // The merged table (moments in metres).
  association::Contingency merge(double voxel_size);

 private:
  static std::uint64_t pair_key(int detection, std::int32_t instance) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(detection)) << 32) |
           static_cast<std::uint32_t>(instance);
  }
  const SegmentLabels& labels_;
  tbb::enumerable_thread_specific<Tally> tallies_;
};

}  // namespace pvdb
