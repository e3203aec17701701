#pragma once
// Pass 1's association tallies, shared by the two sensor front ends. For every voxel visible near
// the observed surface, a front end records the segment its pixel or point shows and the voxel's
// current instance; the per-thread tallies merge into the frame's Contingency with integer sums,
// so the table is the same however the work was split. Internal to the engine.
//
// The tallies are flat arrays: a detection is a row index (0 .. D-1) and a thread gives each thing
// instance it meets a slot (instance id -> slot through one array over the instance ids), so a
// record is a few array increments, and the merge maps slots onto the sorted target columns.
#include <tbb/enumerable_thread_specific.h>

#include <cstdint>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

#include "association/contingency.h"

namespace pvdb {

// An allocator whose value-initialisation leaves the value unwritten, so that resize() of a large
// buffer costs no pass over it (the caller writes every element itself).
template <class T>
struct DefaultInitAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };
  DefaultInitAllocator() = default;
  template <class U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible<U>::value) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

// Per leaf of a frame's band, 512 entries: the segment a visible voxel saw, -1 none. Reused from
// frame to frame (its memory stays mapped); pass 1 writes each leaf's entries once.
using SegmentBuffer = std::vector<std::int32_t, DefaultInitAllocator<std::int32_t>>;
// Per leaf, 8 words: bit n of word n / 64 set when entry n of the leaf's SegmentBuffer was written
// with a segment (>= 0), so the vote visits only those voxels.
using LabelledMasks = std::vector<std::uint64_t, DefaultInitAllocator<std::uint64_t>>;
constexpr int kMaskWords = 8;

// What the tallies need to know of a frame's segments.
struct SegmentLabels {
  std::vector<int> detection_of_segment;  // segment -> detection row, -1 for stuff/void/ignored
  int num_detections = 0;
  const std::vector<char>* is_thing_instance = nullptr;  // indexed by instance id
  bool moments = false;  // accumulate voxel-set moments (Bhattacharyya)
  float weight_cap = 4.0f;  // instance weights are tallied up to this (vote_weight_units)
};

class LabelTallies {
 public:
  struct Tally {
    std::vector<std::int32_t> slot_of_instance;  // instance id -> slot, -1 = none yet
    std::vector<std::int32_t> instance_of_slot;
    std::vector<std::int64_t> target;           // per slot: visible voxels of the instance
    std::vector<std::int64_t> target_labelled;  // ... seen at a labelled pixel
    std::vector<std::int64_t> joint;            // slot-major: [slot * D + detection] -> voxels
    std::vector<std::int64_t> target_labelled_weight;  // per slot: vote_weight_units of those
    std::vector<std::int64_t> joint_weight;            // as joint, in vote_weight_units
    std::vector<std::int64_t> detection_size;
    std::vector<std::int64_t> detection_mapped;  // detection voxels already carrying an instance
    std::vector<std::int64_t> detection_mapped_weight;  // ... their vote_weight_units
    std::vector<association::Moments> detection_moments;
    std::vector<association::Moments> target_moments;  // per slot
  };

  explicit LabelTallies(const SegmentLabels& labels);

  Tally& local() { return tallies_.local(); }

  // One visible voxel at index (x, y, z), currently of instance `current` with instance weight
  // `weight`, seen showing `segment` (-1 = void).
  void record(Tally& tally, int x, int y, int z, std::int32_t current, float weight,
              int segment) const {
    const std::vector<char>& thing = *labels_.is_thing_instance;
    const bool current_is_thing =
        current > 0 && current < static_cast<std::int32_t>(thing.size()) && thing[current];
    const std::int64_t units =
        current != 0 ? association::vote_weight_units(weight, labels_.weight_cap) : 0;
    int slot = -1;
    if (current_is_thing) {
      slot = slot_of(tally, current);
      ++tally.target[slot];
      if (segment >= 0) {
        ++tally.target_labelled[slot];
        tally.target_labelled_weight[slot] += units;
      }
      if (labels_.moments) tally.target_moments[slot].add(x, y, z);
    }
    const int det = segment >= 0 ? labels_.detection_of_segment[segment] : -1;
    if (det < 0) return;
    ++tally.detection_size[det];
    if (current != 0) {
      ++tally.detection_mapped[det];
      tally.detection_mapped_weight[det] += units;
    }
    if (labels_.moments) tally.detection_moments[det].add(x, y, z);
    if (slot < 0) return;
    const std::size_t cell = static_cast<std::size_t>(slot) * labels_.num_detections + det;
    ++tally.joint[cell];
    tally.joint_weight[cell] += units;
  }

  // The merged table (moments in metres).
  association::Contingency merge(double voxel_size);

 private:
  int slot_of(Tally& tally, std::int32_t instance) const {
    std::int32_t& slot = tally.slot_of_instance[instance];
    if (slot < 0) slot = add_slot(tally, instance);
    return slot;
  }
  std::int32_t add_slot(Tally& tally, std::int32_t instance) const;

  const SegmentLabels& labels_;
  tbb::enumerable_thread_specific<Tally> tallies_;
};

}  // namespace pvdb
