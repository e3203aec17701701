#include "association/merge_evidence.h"

#include <algorithm>
#include <stdexcept>

namespace pvdb::association {

namespace {

void sort_unique(std::vector<IdPair>& pairs) {
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
}

IdPair ordered(std::int32_t a, std::int32_t b) { return a < b ? IdPair{a, b} : IdPair{b, a}; }

}  // namespace

PairEvidence pair_evidence(const Contingency& table,
                           const std::vector<std::int32_t>& instance_for_detection,
                           const MergeOptions& options) {
  check(table);
  const int rows = table.num_detections, cols = static_cast<int>(table.targets.size());
  if (instance_for_detection.size() != static_cast<std::size_t>(rows))
    throw std::invalid_argument("merge evidence: one instance per detection expected");
  const std::vector<std::int64_t>& n = union_detection_sizes(table, true);
  const std::vector<std::int64_t>& m = union_target_sizes(table, true);
  PairEvidence evidence;
  for (int d = 0; d < rows; ++d) {
    std::vector<int> inside;
    std::int64_t joint = 0, sizes = 0;
    double best = 0;
    for (int t = 0; t < cols; ++t) {
      const std::int64_t c = table.at(d, t);
      if (m[t] < options.min_voxels || c == 0 || c < options.coverage * table.target_size[t])
        continue;
      inside.push_back(t);
      joint += c;
      sizes += m[t];
      best = std::max(best, static_cast<double>(c) / static_cast<double>(n[d] + m[t] - c));
    }
    if (inside.size() < 2) continue;
    const double together = static_cast<double>(joint) / static_cast<double>(n[d] + sizes - joint);
    if (together < best + options.union_margin) continue;
    for (std::size_t i = 0; i < inside.size(); ++i)
      for (std::size_t j = i + 1; j < inside.size(); ++j)
        evidence.together.push_back(ordered(table.targets[inside[i]], table.targets[inside[j]]));
  }
  std::vector<std::int32_t> matched;
  for (int t = 0; t < cols; ++t) {
    // Each detection carries one id, so two distinct matched targets are two detections.
    if (std::find(instance_for_detection.begin(), instance_for_detection.end(), table.targets[t]) !=
        instance_for_detection.end())
      matched.push_back(table.targets[t]);
  }
  for (std::size_t i = 0; i < matched.size(); ++i)
    for (std::size_t j = i + 1; j < matched.size(); ++j)
      evidence.apart.push_back(ordered(matched[i], matched[j]));
  sort_unique(evidence.together);
  sort_unique(evidence.apart);
  return evidence;
}

bool should_merge(int together, int apart, const MergeCandidate& a, const MergeCandidate& b,
                  bool same_class, const MergeOptions& options) {
  auto established = [&](const MergeCandidate& c) {
    return c.matched_frames >= options.min_matched_frames ||
           (same_class && options.min_age_frames > 0 && c.age_frames >= options.min_age_frames);
  };
  return together > 0 && together >= options.min_together &&
         together >= options.apart_ratio * apart && established(a) && established(b);
}

}  // namespace pvdb::association
