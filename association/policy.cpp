#include "association/policy.h"

#include <cmath>
#include <stdexcept>

#include "association/greedy.h"
#include "association/lap.h"

namespace pvdb::association {
namespace {

// Relative slack on the threshold comparison: row normalisation rounds, so k equal candidates
// can come out a few ulps below 1/k; the comparison must not hinge on that rounding.
constexpr double kRoundingSlack = 1e-12;

}  // namespace

double detection_threshold(const AssociationOptions& options, int candidates, int num_detections) {
  if (candidates <= 0) return 0.0;
  double base = options.value;
  if (options.rule == ThresholdRule::kPaper) base = 1.0 / candidates;
  if (options.rule == ThresholdRule::kReleased) base = kReleasedBase / num_detections;
  return base * options.multiplier;
}

AssociationResult associate(const Contingency& table, const AssociationOptions& options) {
  const Matrix raw = options.likelihood == Likelihood::kIoU
                         ? iou_matrix(table)
                         : bhattacharyya_matrix(table, options.covariance_regulariser);
  const int rows = raw.rows;
  AssociationResult result;
  result.instance_for_detection.assign(rows, 0);
  result.likelihood.assign(rows, 0.0);
  result.score.assign(rows, 0.0);
  result.threshold.assign(rows, 0.0);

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
  for (std::int32_t id : result.instance_for_detection)
    (id != 0 ? result.matches : result.new_instances)++;
  return result;
}

Method parse_method(const std::string& text) {
  if (text == "hungarian") return Method::kHungarian;
  if (text == "greedy") return Method::kGreedy;
  throw std::invalid_argument("association method: expected hungarian or greedy, got '" + text +
                              "'");
}

Likelihood parse_likelihood(const std::string& text) {
  if (text == "iou") return Likelihood::kIoU;
  if (text == "bhattacharyya") return Likelihood::kBhattacharyya;
  throw std::invalid_argument("association likelihood: expected iou or bhattacharyya, got '" +
                              text + "'");
}

ThresholdChoice parse_threshold(const std::string& text) {
  if (text == "paper") return {ThresholdRule::kPaper, 0.0};
  if (text == "released") return {ThresholdRule::kReleased, 0.0};
  const std::string problem =
      "association threshold: expected paper, released or a number in [0, 1], got '" + text + "'";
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
  return method == Method::kHungarian ? "hungarian" : "greedy";
}

std::string to_string(Likelihood likelihood) {
  return likelihood == Likelihood::kIoU ? "iou" : "bhattacharyya";
}

std::string to_string(ThresholdRule rule) {
  switch (rule) {
    case ThresholdRule::kPaper:
      return "paper";
    case ThresholdRule::kReleased:
      return "released";
    case ThresholdRule::kFixed:
      break;
  }
  return "fixed";
}

}  // namespace pvdb::association
