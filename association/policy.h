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
// Lap (the gated LAP, this project's default): "start a new instance" is a choice inside the
//   optimisation rather than a threshold applied after it.
//   1. s[d,t] = IoU'[d,t] * (1 - class_weight * (1 - p_t(c_d))), where IoU' = C / (N'_d + M'_t - C)
//      counts in the union only what the map can know (detection voxels that already carry an
//      instance, target voxels seen at labelled pixels; the raw N_d, M_t when those are not
//      measured); with weighted_iou (and weight tallies) each of those voxels counts by its
//      capped instance weight, so that labels the map holds firmly weigh more than labels one
//      or two frames painted. A target matched in fewer than young_frames frames since its birth
//      is compared by voxel counts even then: all its labels are one vote old, so by weight the
//      established labels around it (a picture first mapped as wall) would hold every detection
//      of it under birth_iou, and each frame would start the object anew. p_t(c_d) is the share
//      of target t's class votes (plus class_prior pseudo-votes split evenly between agree and
//      disagree) for the detection's category: an established instance of another class needs
//      more overlap, a fresh one is near neutral.
//   2. The LAP on the D x (T + D) matrix [s | birth], birth[d, T+d] = birth_iou and -inf elsewhere,
//      picks match-or-new jointly. Subtracting each row's birth value leaves the same optimum, so
//      it is solved as the rectangular LAP on gains max(0, s - birth_iou), a zero gain reading as
//      "new instance": a detection whose best pair is taken falls back to its second best.
//   3. An unmatched detection with at least `containment` (> 0; 0 turns the step off) of its N'_d
//      voxels in one target that another detection of the same category matched this frame is a
//      part of that target: the 2D segmenter split one object, or the map holds two objects under
//      one id. History tells them apart: it joins the target when the target was seen whole
//      (matched with no such part) in more than parted_ratio times as many frames as in parts
//      and in at least part_min_whole frames (a target with no such history may be two objects
//      one detection first covered); otherwise it starts a new instance, whose votes let the map
//      separate the two. The frame's whole and parted targets are reported back.
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "association/contingency.h"
#include "association/likelihood.h"

namespace pvdb::association {

enum class Method { kHungarian, kGreedy, kLap };
enum class Likelihood { kIoU, kBhattacharyya };
// kPaper: 1/n_d, n_d the candidates of detection d; kDetections: 1/D, the literal "number of
// possible matches" read as the frame's detections; kReleased: 0.25/D; kFixed: a value.
enum class ThresholdRule { kPaper, kDetections, kReleased, kFixed };

// kReleased's numerator: the released code's new-target likelihood.
constexpr double kReleasedBase = 0.25;

// Method::kLap's knobs (see the top of this file); defaults chosen by scripts/association_sweep.
struct LapOptions {
  double birth_iou = 0.15;    // a match must score above this, else a new instance
  double class_weight = 0.5;  // how much class disagreement discounts the score, in [0, 1]
  double class_prior = 1.0;   // pseudo-votes of the class agreement prior, > 0
  double containment = 0.8;   // share of N'_d inside a target matched this frame; 0 = off
  bool known_union = true;    // IoU' over N'_d, M'_t; false: the raw N_d, M_t of every method
  double parted_ratio = 3.0;  // a part joins when whole frames > parted_ratio x parted frames
  int part_min_whole = 2;     // ... and only a target matched whole in at least this many frames
  // Instance weights are tallied up to this many votes (an established voxel), > 0.
  double established_votes = 4.0;
  bool weighted_iou = true;  // step 1's IoU' over instance weights instead of voxel counts
  int young_frames = 1;  // targets matched in fewer frames use voxel counts in step 1 (0 = none)
};

// What the map knows beyond this frame's contingency, for Method::kLap: the category of each
// detection (D entries) and the class votes of each target so far (T entries, table order).
struct MapEvidence {
  std::vector<int> detection_category;
  std::vector<std::map<int, double>> target_votes;
  // Frames each target was matched whole, and in parts (step 3); empty = no history (0, 0).
  std::vector<int> target_whole_frames, target_parted_frames;
};

struct AssociationOptions {
  Method method = Method::kLap;
  Likelihood likelihood = Likelihood::kIoU;
  ThresholdRule rule = ThresholdRule::kPaper;
  double value = 0.0;  // the threshold of kFixed
  double multiplier = 1.0;
  double greedy_iou = 0.25;
  // Hungarian only: a pair whose raw likelihood is below this is never a match (0 = the paper:
  // any overlap may match). Guards the 1/n rule against a lone candidate with a sliver of overlap.
  double min_likelihood = 0.0;
  LapOptions lap;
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
  // kLap: targets matched whole this frame, and targets with a part (step 3), sorted.
  std::vector<std::int32_t> whole_targets, parted_targets;
  // kLap: each part found in step 3 as (the part's detection, the detection that matched its
  // target), by part.
  std::vector<std::pair<int, int>> parts;
};

// threshold(d) * multiplier of the Hungarian policy, for a detection with `candidates` candidate
// targets in a frame of `num_detections` detections (0 candidates gives 0: nothing to match).
double detection_threshold(const AssociationOptions& options, int candidates, int num_detections);

// Runs the policy above. O(D * T) plus the LAP on the D x T matrix. Throws std::invalid_argument
// when check(table) fails, for kBhattacharyya without moments, or when kLap's evidence (null
// allowed: no classes known) has sizes other than D and T.
AssociationResult associate(const Contingency& table, const AssociationOptions& options,
                            const MapEvidence* evidence = nullptr);

// kLap's score matrix s[d,t] of step 1 (D x T).
Matrix lap_scores(const Contingency& table, const LapOptions& options, const MapEvidence* evidence);

// CLI option parsers; each throws std::invalid_argument with a one-line message naming the
// option and the accepted values.
Method parse_method(const std::string& text);          // "lap" | "hungarian" | "greedy"
Likelihood parse_likelihood(const std::string& text);  // "iou" | "bhattacharyya"
struct ThresholdChoice {
  ThresholdRule rule = ThresholdRule::kPaper;
  double value = 0.0;  // set for kFixed
};
// "paper" | "detections" | "released" | number in [0,1]
ThresholdChoice parse_threshold(const std::string& text);

// Names for reports: the words the parsers accept (kFixed reads "fixed").
std::string to_string(Method method);
std::string to_string(Likelihood likelihood);
std::string to_string(ThresholdRule rule);
// --lap-union's word for options' union: "known", "weighted" or "all".
std::string lap_union_name(const LapOptions& options);

}  // namespace pvdb::association
