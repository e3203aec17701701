#include "association/contingency.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace pvdb::association {

void Moments::add(double x, double y, double z) {
  count += 1;
  sum[0] += x;
  sum[1] += y;
  sum[2] += z;
  sum_outer[0] += x * x;
  sum_outer[1] += x * y;
  sum_outer[2] += x * z;
  sum_outer[3] += y * y;
  sum_outer[4] += y * z;
  sum_outer[5] += z * z;
}

void Moments::merge(const Moments& other) {
  count += other.count;
  for (int i = 0; i < 3; ++i) sum[i] += other.sum[i];
  for (int i = 0; i < 6; ++i) sum_outer[i] += other.sum_outer[i];
}

const std::vector<std::int64_t>& union_detection_sizes(const Contingency& table, bool known) {
  return known && !table.detection_mapped.empty() ? table.detection_mapped : table.detection_size;
}

const std::vector<std::int64_t>& union_target_sizes(const Contingency& table, bool known) {
  return known && !table.detection_mapped.empty() ? table.target_labelled : table.target_size;
}

int largest_target(const Contingency& table, int d) {
  int best = -1;
  for (int t = 0; t < static_cast<int>(table.targets.size()); ++t)
    if (table.at(d, t) > 0 && (best < 0 || table.at(d, t) > table.at(d, best))) best = t;
  return best;
}

void check(const Contingency& table) {
  auto fail = [](const std::string& problem) {
    throw std::invalid_argument("contingency table: " + problem);
  };
  const int rows = table.num_detections;
  if (rows < 0) fail("negative number of detections");
  const std::size_t cols = table.targets.size();
  if (table.joint.size() != static_cast<std::size_t>(rows) * cols) fail("joint is not D x T");
  if (table.detection_size.size() != static_cast<std::size_t>(rows)) fail("N_d is not of size D");
  if (table.target_size.size() != cols) fail("M_t is not of size T");
  for (std::size_t t = 0; t < cols; ++t) {
    if (table.targets[t] == 0) fail("target id 0 (0 means no instance)");
    if (t > 0 && table.targets[t - 1] >= table.targets[t]) fail("targets not sorted and distinct");
  }
  for (auto n : table.detection_size)
    if (n < 0) fail("negative detection size");
  for (auto m : table.target_size)
    if (m < 0) fail("negative target size");
  for (int d = 0; d < rows; ++d)
    for (std::size_t t = 0; t < cols; ++t) {
      const std::int64_t c = table.at(d, static_cast<int>(t));
      if (c < 0 || c > std::min(table.detection_size[d], table.target_size[t]))
        fail("joint count outside [0, min(N_d, M_t)]");
    }
  const bool no_mapped = table.detection_mapped.empty() && table.target_labelled.empty();
  const bool full_mapped = table.detection_mapped.size() == static_cast<std::size_t>(rows) &&
                           table.target_labelled.size() == cols;
  if (!no_mapped && !full_mapped) fail("N'_d and M'_t are not of sizes D and T");
  if (full_mapped) {
    for (int d = 0; d < rows; ++d)
      if (table.detection_mapped[d] < 0 || table.detection_mapped[d] > table.detection_size[d])
        fail("N'_d outside [0, N_d]");
    for (std::size_t t = 0; t < cols; ++t)
      if (table.target_labelled[t] < 0 || table.target_labelled[t] > table.target_size[t])
        fail("M'_t outside [0, M_t]");
    for (int d = 0; d < rows; ++d)
      for (std::size_t t = 0; t < cols; ++t) {
        const std::int64_t c = table.at(d, static_cast<int>(t));
        if (c > table.detection_mapped[d] || c > table.target_labelled[t])
          fail("joint count above N'_d or M'_t");
      }
  }
  const bool no_weights = table.joint_weight.empty() && table.detection_mapped_weight.empty() &&
                          table.target_labelled_weight.empty();
  const bool full_weights =
      full_mapped && table.joint_weight.size() == table.joint.size() &&
      table.detection_mapped_weight.size() == static_cast<std::size_t>(rows) &&
      table.target_labelled_weight.size() == cols;
  if (!no_weights && !full_weights)
    fail("weight tallies are not of sizes D x T, D and T beside N'_d and M'_t");
  if (full_weights) {
    for (int d = 0; d < rows; ++d)
      if (table.detection_mapped_weight[d] < table.detection_mapped[d])
        fail("weight of N'_d below its voxel count");
    for (std::size_t t = 0; t < cols; ++t)
      if (table.target_labelled_weight[t] < table.target_labelled[t])
        fail("weight of M'_t below its voxel count");
    for (int d = 0; d < rows; ++d)
      for (std::size_t t = 0; t < cols; ++t) {
        const std::size_t i = static_cast<std::size_t>(d) * cols + t;
        if (table.joint_weight[i] < table.joint[i] ||
            table.joint_weight[i] > table.detection_mapped_weight[d] ||
            table.joint_weight[i] > table.target_labelled_weight[t])
          fail("joint weight outside [C, min(weight of N'_d, weight of M'_t)]");
      }
  }
  const bool no_moments = table.detection_moments.empty() && table.target_moments.empty();
  const bool full_moments = table.detection_moments.size() == static_cast<std::size_t>(rows) &&
                            table.target_moments.size() == cols;
  if (!no_moments && !full_moments) fail("moment vectors are not of sizes D and T");
  if (table.untouched_size.size() != table.untouched.size())
    fail("untouched instances and their sizes differ in number");
  for (std::size_t u = 0; u < table.untouched.size(); ++u) {
    if (table.untouched[u] == 0) fail("untouched id 0 (0 means no instance)");
    if (u > 0 && table.untouched[u - 1] >= table.untouched[u])
      fail("untouched ids not sorted and distinct");
    if (std::binary_search(table.targets.begin(), table.targets.end(), table.untouched[u]))
      fail("an untouched id is also a target");
    if (table.untouched_size[u] < 0) fail("negative untouched size");
  }
}

}  // namespace pvdb::association
