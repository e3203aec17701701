#pragma once
// The association policy: from one frame's Contingency to an instance id per detection.
//
// Hungarian (the paper's method):
//   1. L = raw likelihood matrix, D x T (IoU over visible voxels, or exp(-D_B) of Gaussian fits).
//   2. P = L with each row divided by its sum (a distribution over that detection's candidates,
//      the targets with L > 0; a row without candidates stays zero).
//   3. The rectangular LAP maximising sum P[d, t] is solved on P (equivalently the zero-padded
//      square matrix: a detection paired with a dummy column is unmatched).
//   4. A detection d paired with t keeps targets[t] iff L[d,t] > 0 and P[d,t] >= threshold(d) *
//      multiplier (up to a 1e-12 relative rounding slack); otherwise (and when unpaired) it needs a
//      new id. threshold(d) is
//        kPaper:    1 / n_d, n_d = number of candidates of d (the mean of d's distribution);
//        kReleased: 0.25 / D, D = number of detections in the frame (the authors' released code);
//        kFixed:    value.
// Greedy (PanopticFusion's baseline): greedy_assignment on L with threshold greedy_iou (strictly
//   greater matches); rule, value and multiplier are not used.
#include <cstdint>
#include <string>
#include <vector>

#include "association/contingency.h"
#include "association/likelihood.h"

namespace pvdb::association {

enum class Method { kHungarian, kGreedy };
enum class Likelihood { kIoU, kBhattacharyya };
enum class ThresholdRule { kPaper, kReleased, kFixed };

// kReleased's numerator: the released code's new-target likelihood.
constexpr double kReleasedBase = 0.25;

struct AssociationOptions {
  Method method = Method::kHungarian;
  Likelihood likelihood = Likelihood::kIoU;
  ThresholdRule rule = ThresholdRule::kPaper;
  double value = 0.0;  // the threshold of kFixed
  double multiplier = 1.0;
  double greedy_iou = 0.25;
  // Hungarian only: a pair whose raw likelihood is below this is never a match (0 = the paper:
  // any overlap may match). Guards the 1/n rule against a lone candidate with a sliver of overlap.
  double min_likelihood = 0.0;
  // m^2 added to each covariance diagonal for kBhattacharyya; set it to voxel_variance(voxel size).
  double covariance_regulariser = voxel_variance(0.05);
};

struct AssociationResult {
  std::vector<std::int32_t> instance_for_detection;  // matched target id, or 0: needs a new id
  std::vector<double> likelihood;  // L of the proposed pair (0 when none was proposed)
  std::vector<double> score;       // the value compared with threshold: P (Hungarian) or L (greedy)
  std::vector<double> threshold;   // what score had to reach (Hungarian: >=, greedy: >)
  int matches = 0;                 // detections given an existing id
  int new_instances = 0;           // detections needing a new id
};

// threshold(d) * multiplier of the Hungarian policy, for a detection with `candidates` candidate
// targets in a frame of `num_detections` detections (0 candidates gives 0: nothing to match).
double detection_threshold(const AssociationOptions& options, int candidates, int num_detections);

// Runs the policy above. O(D * T) plus the LAP on the D x T matrix. Throws std::invalid_argument
// when check(table) fails, or for kBhattacharyya without moments.
AssociationResult associate(const Contingency& table, const AssociationOptions& options);

// CLI option parsers; each throws std::invalid_argument with a one-line message naming the
// option and the accepted values.
Method parse_method(const std::string& text);          // "hungarian" | "greedy"
Likelihood parse_likelihood(const std::string& text);  // "iou" | "bhattacharyya"
struct ThresholdChoice {
  ThresholdRule rule = ThresholdRule::kPaper;
  double value = 0.0;  // set for kFixed
};
ThresholdChoice parse_threshold(const std::string& text);  // "paper" | "released" | number in [0,1]

// Names for reports: the words the parsers accept (kFixed reads "fixed").
std::string to_string(Method method);
std::string to_string(Likelihood likelihood);
std::string to_string(ThresholdRule rule);

}  // namespace pvdb::association
