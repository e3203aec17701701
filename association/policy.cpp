#include "association/policy.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "association/greedy.h"
#include "association/lap.h"

namespace pvdb::association {
namespace {

// Relative slack on the threshold comparison: row normalisation rounds, so k equal candidates
// can come out a few ulps below 1/k; the comparison must not hinge on that rounding.
constexpr double kRoundingSlack = 1e-12;

// Target t's entry of a MapEvidence history (whole or parted frames); empty = no history, 0.
int history(const std::vector<int>& frames, int t) { return frames.empty() ? 0 : frames[t]; }

}  // namespace

double detection_threshold(const AssociationOptions& options, int candidates, int num_detections) {
  if (candidates <= 0) return 0.0;
  double base = options.value;
  if (options.rule == ThresholdRule::kPaper) base = 1.0 / candidates;
  if (options.rule == ThresholdRule::kDetections) base = 1.0 / num_detections;
  if (options.rule == ThresholdRule::kReleased) base = kReleasedBase / num_detections;
  return base * options.multiplier;
}

Matrix lap_scores(const Contingency& table, const LapOptions& options,
                  const MapEvidence* evidence) {
  check(table);
  const int rows = table.num_detections, cols = static_cast<int>(table.targets.size());
  if (evidence && (evidence->detection_category.size() != static_cast<std::size_t>(rows) ||
                   evidence->target_votes.size() != static_cast<std::size_t>(cols) ||
                   (!evidence->target_whole_frames.empty() &&
                    evidence->target_whole_frames.size() != static_cast<std::size_t>(cols)) ||
                   evidence->target_whole_frames.size() != evidence->target_parted_frames.size()))
    throw std::invalid_argument("map evidence is not of sizes D and T");
  const std::vector<std::int64_t>& n = union_detection_sizes(table, options.known_union);
  const std::vector<std::int64_t>& m = union_target_sizes(table, options.known_union);
  const bool weighted = options.weighted_iou && options.known_union && !table.joint_weight.empty();
  Matrix s{rows, cols, std::vector<double>(table.joint.size(), 0.0)};
  for (int t = 0; t < cols; ++t) {
    double total = 0;
    if (evidence)
      for (const auto& [category, votes] : evidence->target_votes[t]) total += votes;
    // A target matched in fewer than young_frames frames has no labels older than one vote:
    // counted voxels, not weights.
    const bool young = evidence && history(evidence->target_whole_frames, t) +
                                           history(evidence->target_parted_frames, t) <
                                       options.young_frames;
    const bool by_weight = weighted && !young;
    for (int d = 0; d < rows; ++d) {
      const std::size_t i = static_cast<std::size_t>(d) * cols + t;
      const std::int64_t c = table.joint[i];
      if (c == 0) continue;
      double agreement = 1.0;
      if (evidence) {
        const auto& votes = evidence->target_votes[t];
        const auto it = votes.find(evidence->detection_category[d]);
        const double own = it == votes.end() ? 0.0 : it->second;
        agreement = (own + 0.5 * options.class_prior) / (total + options.class_prior);
      }
      const double iou = by_weight ? static_cast<double>(table.joint_weight[i]) /
                                         static_cast<double>(table.detection_mapped_weight[d] +
                                                             table.target_labelled_weight[t] -
                                                             table.joint_weight[i])
                                   : static_cast<double>(c) / static_cast<double>(n[d] + m[t] - c);
      s.values[i] = iou * (1.0 - options.class_weight * (1.0 - agreement));
    }
  }
  return s;
}

namespace {

void associate_lap(const Contingency& table, const AssociationOptions& options,
                   const MapEvidence* evidence, AssociationResult& result) {
  const LapOptions& lap = options.lap;
  const Matrix s = lap_scores(table, lap, evidence);
  const int rows = s.rows, cols = s.cols;
  std::vector<double> gain(s.values.size());
  for (std::size_t i = 0; i < gain.size(); ++i)
    gain[i] = std::max(0.0, s.values[i] - lap.birth_iou);
  const std::vector<int> pick = solve_assignment_max(gain, rows, cols);
  std::vector<int> column(rows, -1);
  for (int d = 0; d < rows; ++d) {
    result.threshold[d] = lap.birth_iou;
    if (pick[d] < 0) continue;
    result.likelihood[d] = result.score[d] = s(d, pick[d]);
    if (gain[static_cast<std::size_t>(d) * cols + pick[d]] > 0) column[d] = pick[d];
  }
  // Step 3: parts of a target another detection of the same category matched.
  const std::vector<std::int64_t>& n = union_detection_sizes(table, lap.known_union);
  const std::vector<int> matched = column;
  std::vector<char> parted(cols, 0);
  for (int d = 0; d < rows; ++d) {
    if (lap.containment <= 0 || matched[d] >= 0 || n[d] == 0) continue;
    const int best = largest_target(table, d);
    if (best < 0 || static_cast<double>(table.at(d, best)) < lap.containment * n[d]) continue;
    for (int other = 0; other < rows; ++other) {
      const bool same_category =
          !evidence || evidence->detection_category[other] == evidence->detection_category[d];
      if (other == d || matched[other] != best || !same_category) continue;
      parted[best] = 1;
      result.parts.push_back({d, other});
      const bool seen_whole =
          evidence &&
          history(evidence->target_whole_frames, best) >
              lap.parted_ratio * history(evidence->target_parted_frames, best) &&
          history(evidence->target_whole_frames, best) >= lap.part_min_whole;
      if (seen_whole) {
        column[d] = best;
        result.likelihood[d] = result.score[d] = s(d, best);
      }
      break;
    }
  }
  for (int t = 0; t < cols; ++t) {
    const bool is_matched = std::find(matched.begin(), matched.end(), t) != matched.end();
    if (parted[t])
      result.parted_targets.push_back(table.targets[t]);
    else if (is_matched)
      result.whole_targets.push_back(table.targets[t]);
  }
  for (int d = 0; d < rows; ++d)
    if (column[d] >= 0) result.instance_for_detection[d] = table.targets[column[d]];
}

// Greedy and the paper's Hungarian: the pairing first, then each pair against its threshold.
void associate_thresholded(const Contingency& table, const AssociationOptions& options,
                           AssociationResult& result) {
  const int rows = table.num_detections;
  const Matrix raw = options.likelihood == Likelihood::kIoU
                         ? iou_matrix(table)
                         : bhattacharyya_matrix(table, options.covariance_regulariser);
  if (options.method == Method::kGreedy) {
    const std::vector<int> pick =
        greedy_assignment(raw.values, rows, raw.cols, table.detection_size, options.greedy_iou);
    for (int d = 0; d < rows; ++d) {
      result.threshold[d] = options.greedy_iou;
      if (pick[d] < 0) continue;
      result.likelihood[d] = result.score[d] = raw(d, pick[d]);
      result.instance_for_detection[d] = table.targets[pick[d]];
    }
  } else {
    const Matrix normalised = normalise_rows(raw);
    const std::vector<int> pick = solve_assignment_max(normalised.values, rows, raw.cols);
    for (int d = 0; d < rows; ++d) {
      result.threshold[d] = detection_threshold(options, candidate_count(raw, d), rows);
      if (pick[d] < 0) continue;
      result.likelihood[d] = raw(d, pick[d]);
      result.score[d] = normalised(d, pick[d]);
      if (result.likelihood[d] > 0 && result.likelihood[d] >= options.min_likelihood &&
          result.score[d] >= result.threshold[d] * (1.0 - kRoundingSlack))
        result.instance_for_detection[d] = table.targets[pick[d]];
    }
  }
}

}  // namespace

AssociationResult associate(const Contingency& table, const AssociationOptions& options,
                            const MapEvidence* evidence) {
  check(table);  // before sizing the result by D
  AssociationResult result;
  const int rows = table.num_detections;
  result.instance_for_detection.assign(rows, 0);
  result.likelihood.assign(rows, 0.0);
  result.score.assign(rows, 0.0);
  result.threshold.assign(rows, 0.0);
  if (options.method == Method::kLap) {
    associate_lap(table, options, evidence, result);
  } else {
    associate_thresholded(table, options, result);
  }
  for (std::int32_t id : result.instance_for_detection)
    (id != 0 ? result.matches : result.new_instances)++;
  return result;
}

Method parse_method(const std::string& text) {
  if (text == "lap") return Method::kLap;
  if (text == "hungarian") return Method::kHungarian;
  if (text == "greedy") return Method::kGreedy;
  throw std::invalid_argument("association method: expected lap, hungarian or greedy, got '" +
                              text + "'");
}

Likelihood parse_likelihood(const std::string& text) {
  if (text == "iou") return Likelihood::kIoU;
  if (text == "bhattacharyya") return Likelihood::kBhattacharyya;
  throw std::invalid_argument("association likelihood: expected iou or bhattacharyya, got '" +
                              text + "'");
}

ThresholdChoice parse_threshold(const std::string& text) {
  if (text == "paper") return {ThresholdRule::kPaper, 0.0};
  if (text == "detections") return {ThresholdRule::kDetections, 0.0};
  if (text == "released") return {ThresholdRule::kReleased, 0.0};
  const std::string problem =
      "association threshold: expected paper, detections, released or a number in [0, 1], got '" +
      text + "'";
  // Plain decimal numbers only: std::stod alone would also take leading spaces and hex floats.
  if (text.empty() || text.find_first_not_of("0123456789.eE+-") != std::string::npos)
    throw std::invalid_argument(problem);
  std::size_t used = 0;
  double value = 0.0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    throw std::invalid_argument(problem);
  }
  if (used != text.size() || !std::isfinite(value) || value < 0.0 || value > 1.0)
    throw std::invalid_argument(problem);
  return {ThresholdRule::kFixed, value};
}

std::string to_string(Method method) {
  switch (method) {
    case Method::kLap:
      return "lap";
    case Method::kHungarian:
      return "hungarian";
    case Method::kGreedy:
      break;
  }
  return "greedy";
}

std::string to_string(Likelihood likelihood) {
  return likelihood == Likelihood::kIoU ? "iou" : "bhattacharyya";
}

std::string to_string(ThresholdRule rule) {
  switch (rule) {
    case ThresholdRule::kPaper:
      return "paper";
    case ThresholdRule::kDetections:
      return "detections";
    case ThresholdRule::kReleased:
      return "released";
    case ThresholdRule::kFixed:
      break;
  }
  return "fixed";
}

std::string lap_union_name(const LapOptions& options) {
  if (!options.known_union) return "all";
  return options.weighted_iou ? "weighted" : "known";
}

}  // namespace pvdb::association
