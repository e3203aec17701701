#pragma once
// What the integration pass measures for association in one frame, over the voxels visible in
// that frame near the observed surface: for each (detection, current voxel instance) pair the
// number of voxels in both, plus each side's total. Everything IoU needs for all pairs at once.
#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

namespace pvdb::association {

// First and second moments of a voxel set (positions in metres), for Gaussian fits.
struct Moments {
  double count = 0;
  std::array<double, 3> sum{};        // sum of x
  std::array<double, 6> sum_outer{};  // sum of x x^T: xx, xy, xz, yy, yz, zz
  void add(double x, double y, double z);
  void merge(const Moments& other);
};

struct Contingency {
  int num_detections = 0;             // rows d = 0..D-1 (the frame's thing segments)
  std::vector<std::int32_t> targets;  // columns: map instance ids (thing instances), sorted
  std::vector<std::int64_t>
      joint;  // D x T row-major: voxels of detection d with instance targets[t]
  std::vector<std::int64_t> detection_size;  // N_d: visible voxels whose pixel shows detection d
  std::vector<std::int64_t>
      target_size;  // M_t: visible voxels whose current instance is targets[t]
  // Optional (empty = not measured), for the gated LAP's union over what the map can know:
  // N'_d: voxels of detection d that already carry an instance (thing or stuff) in the map;
  // M'_t: voxels of targets[t] seen at a labelled pixel (a segment, not void).
  std::vector<std::int64_t> detection_mapped, target_labelled;
  // Optional (empty = not measured; only with N'_d and M'_t), how established the map's labels
  // are: each voxel's instance weight, capped and in fixed point (vote_weight_units), summed over
  // the voxels of C[d,t] (joint_weight, D x T), of N'_d (detection_mapped_weight) and of M'_t
  // (target_labelled_weight).
  std::vector<std::int64_t> joint_weight, detection_mapped_weight, target_labelled_weight;
  // Filled only for the Bhattacharyya likelihood: moments of each detection's and target's voxels.
  std::vector<Moments> detection_moments, target_moments;
  // Optional (empty = not measured), for merge evidence: the thing instances in view that share
  // no voxel with any detection (sorted, none of them a target) and their visible voxels.
  std::vector<std::int32_t> untouched;
  std::vector<std::int64_t> untouched_size;

  std::int64_t at(int d, int t) const {
    return joint[static_cast<std::size_t>(d) * targets.size() + t];
  }
};

// A voxel's instance weight as the integer the weight tallies sum: min(weight, cap) in units of
// 1/16 vote, at least 1 (a voxel that lost its last vote still counts a little), so that the sums
// are exact, the same for any split of the work, and positive for every voxel they count.
inline std::int64_t vote_weight_units(float weight, float cap) {
  const float w = weight < cap ? weight : cap;
  return w > 0 ? std::max<std::int64_t>(1, static_cast<std::int64_t>(w * 16.0f + 0.5f)) : 1;
}

// The sizes the union of an IoU counts: N'_d and M'_t when `known` is set and they were measured,
// else N_d and M_t.
const std::vector<std::int64_t>& union_detection_sizes(const Contingency& table, bool known);
const std::vector<std::int64_t>& union_target_sizes(const Contingency& table, bool known);

// The column holding the most voxels of detection d (ties: the lowest), or -1 when d shares none
// with any target. O(T).
int largest_target(const Contingency& table, int d);

// Throws std::invalid_argument unless the table is consistent: sizes match D and T, targets are
// sorted, distinct and non-zero, counts are non-negative, every C[d,t] <= min(N_d, M_t), the
// moment vectors are either empty or of sizes D and T, and N'_d, M'_t are either both empty or of
// sizes D and T with C[d,t] <= N'_d <= N_d and C[d,t] <= M'_t <= M_t, and the weight tallies are
// either all empty or (with N'_d, M'_t) of sizes D x T, D and T, each at least the voxels it sums
// and joint_weight[d,t] at most detection_mapped_weight[d] and target_labelled_weight[t], and the
// untouched instances are sorted, distinct, non-zero, not targets, with one non-negative size each.
void check(const Contingency& table);

}  // namespace pvdb::association
