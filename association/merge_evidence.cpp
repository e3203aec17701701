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
    const bool closes_shortfall =
        options.deficit_share > 0 && 1 - together <= (1 - best) * (1 - options.deficit_share);
    if (together < best + options.union_margin && !closes_shortfall) continue;
    const std::int32_t carried = instance_for_detection[d];
    for (std::size_t i = 0; i < inside.size(); ++i)
      for (std::size_t j = i + 1; j < inside.size(); ++j) {
        const std::int32_t a = table.targets[inside[i]], b = table.targets[inside[j]];
        evidence.together.push_back(ordered(a, b));
        if (carried == a || carried == b) evidence.together_carried.push_back(ordered(a, b));
      }
  }
  // Each detection carries one id, so two distinct carried ids are two detections. Matched: the
  // carried targets; born: ids created this frame (not targets).
  std::vector<std::int32_t> matched, born;
  for (std::int32_t id : instance_for_detection)
    if (id != 0)
      (std::binary_search(table.targets.begin(), table.targets.end(), id) ? matched : born)
          .push_back(id);
  for (std::vector<std::int32_t>* ids : {&matched, &born}) {
    std::sort(ids->begin(), ids->end());
    ids->erase(std::unique(ids->begin(), ids->end()), ids->end());
  }
  for (std::size_t i = 0; i < matched.size(); ++i)
    for (std::size_t j = i + 1; j < matched.size(); ++j)
      evidence.apart.push_back(ordered(matched[i], matched[j]));
  for (int d = 0; d < rows; ++d) {
    const std::int32_t a = instance_for_detection[d];
    if (a == 0) continue;
    for (int t = 0; t < cols; ++t) {
      const std::int32_t b = table.targets[t];
      if (b == a || std::binary_search(matched.begin(), matched.end(), b)) continue;
      if (table.target_size[t] >= options.min_voxels &&
          table.at(d, t) < options.coverage * table.target_size[t])
        evidence.excluded.push_back(ordered(a, b));
    }
    for (std::size_t u = 0; u < table.untouched.size(); ++u)
      if (table.untouched_size[u] >= options.min_voxels)
        evidence.excluded.push_back(ordered(a, table.untouched[u]));
    // An id born this frame was another detection's: in view, outside this one. (Not apart: a
    // birth beside a match is as often a 2D split of one object, which later merges mend.)
    for (std::int32_t b : born)
      if (b != a) evidence.excluded.push_back(ordered(a, b));
  }
  sort_unique(evidence.together);
  sort_unique(evidence.together_carried);
  sort_unique(evidence.apart);
  sort_unique(evidence.excluded);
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
