// The association policy on hand-computed tables: every threshold rule, greedy vs Hungarian,
// zero-likelihood pairs, Bhattacharyya, and the CLI parsers.
#include <catch2/catch.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "association/policy.h"

using namespace pvdb::association;

namespace {

// Targets {7, 9}; IoU [[1/2, 1/7], [1/13, 1/2]]; normalised [[7/9, 2/9], [2/15, 13/15]].
Contingency clear_table() {
  Contingency t;
  t.num_detections = 2;
  t.targets = {7, 9};
  t.joint = {6, 2, 1, 4};
  t.detection_size = {10, 6};
  t.target_size = {8, 6};
  return t;
}

// Targets {3, 8}; N = (10, 4), M = (10, 5), C = [[4, 2], [4, 0]]:
// IoU [[1/4, 2/13], [2/5, 0]], normalised [[13/21, 8/21], [1, 0]]. The LAP pairs d0-t1 (8/21)
// and d1-t0 (1): total 29/21 against 13/21 for d0-t0.
Contingency contested_table() {
  Contingency t;
  t.num_detections = 2;
  t.targets = {3, 8};
  t.joint = {4, 2, 4, 0};
  t.detection_size = {10, 4};
  t.target_size = {10, 5};
  return t;
}

AssociationOptions with_rule(ThresholdRule rule, double value = 0.0, double multiplier = 1.0) {
  AssociationOptions o;
  o.method = Method::kHungarian;
  o.rule = rule;
  o.value = value;
  o.multiplier = multiplier;
  return o;
}

using Ids = std::vector<std::int32_t>;

}  // namespace

TEST_CASE("a detection's largest target: most voxels, ties to the lower column, -1 for none",
          "[policy]") {
  Contingency t;
  t.num_detections = 3;
  t.targets = {2, 5, 7};
  t.joint = {1, 4, 4, 0, 0, 0, 0, 0, 3};
  t.detection_size = {9, 2, 3};
  t.target_size = {1, 4, 7};
  CHECK(largest_target(t, 0) == 1);  // 4 and 4: the lower column
  CHECK(largest_target(t, 1) == -1);
  CHECK(largest_target(t, 2) == 2);
  CHECK(largest_target(clear_table(), 1) == 1);
}

TEST_CASE("threshold rules on hand values", "[policy]") {
  CHECK(detection_threshold(with_rule(ThresholdRule::kPaper), 3, 5) == Approx(1.0 / 3.0));
  CHECK(detection_threshold(with_rule(ThresholdRule::kReleased), 3, 4) == Approx(0.0625));
  CHECK(detection_threshold(with_rule(ThresholdRule::kFixed, 0.3, 2.0), 3, 4) == Approx(0.6));
  CHECK(detection_threshold(with_rule(ThresholdRule::kPaper, 0, 1.5), 2, 4) == Approx(0.75));
  CHECK(detection_threshold(with_rule(ThresholdRule::kPaper), 0, 4) == 0.0);
}

TEST_CASE("Hungarian with the paper rule on a clear table", "[policy]") {
  const AssociationResult r = associate(clear_table(), with_rule(ThresholdRule::kPaper));
  CHECK(r.instance_for_detection == Ids{7, 9});
  CHECK(r.likelihood[0] == Approx(0.5));
  CHECK(r.likelihood[1] == Approx(0.5));
  CHECK(r.score[0] == Approx(7.0 / 9.0));
  CHECK(r.score[1] == Approx(13.0 / 15.0));
  CHECK(r.threshold == std::vector<double>{0.5, 0.5});
  CHECK(r.matches == 2);
  CHECK(r.new_instances == 0);
}

TEST_CASE("fixed threshold and multiplier", "[policy]") {
  // 7/9 = 0.778 < 0.8 <= 13/15 = 0.867.
  const Ids expected{0, 9};
  const auto fixed = associate(clear_table(), with_rule(ThresholdRule::kFixed, 0.8));
  CHECK(fixed.instance_for_detection == expected);
  CHECK(fixed.matches == 1);
  CHECK(fixed.new_instances == 1);
  const auto scaled = associate(clear_table(), with_rule(ThresholdRule::kPaper, 0, 1.6));
  CHECK(scaled.instance_for_detection == expected);
  CHECK(scaled.threshold[0] == Approx(0.8));
}

TEST_CASE("each rule on a contested table", "[policy]") {
  // d0 is paired with t1 at 8/21 = 0.381; d1 with t0 at 1 (its only candidate).
  const auto paper = associate(contested_table(), with_rule(ThresholdRule::kPaper));
  CHECK(paper.instance_for_detection == Ids{0, 3});  // 0.381 < 1/2; 1 >= 1/1
  CHECK(paper.threshold == std::vector<double>{0.5, 1.0});
  CHECK(paper.score[0] == Approx(8.0 / 21.0));
  CHECK(paper.likelihood[0] == Approx(2.0 / 13.0));

  const auto released = associate(contested_table(), with_rule(ThresholdRule::kReleased));
  CHECK(released.instance_for_detection == Ids{8, 3});  // threshold 0.25 / 2 = 0.125
  CHECK(released.threshold[0] == Approx(0.125));

  CHECK(
      associate(contested_table(), with_rule(ThresholdRule::kFixed, 0.38)).instance_for_detection ==
      Ids{8, 3});
  CHECK(
      associate(contested_table(), with_rule(ThresholdRule::kFixed, 0.39)).instance_for_detection ==
      Ids{0, 3});
}

TEST_CASE("greedy on the contested table", "[policy]") {
  AssociationOptions o;
  o.method = Method::kGreedy;
  // d0 (larger) goes first; its best IoU 1/4 is not > 0.25, so it is new; d1 takes t0 at 2/5.
  const auto strict = associate(contested_table(), o);
  CHECK(strict.instance_for_detection == Ids{0, 3});
  CHECK(strict.score[1] == Approx(0.4));
  CHECK(strict.threshold == std::vector<double>{0.25, 0.25});
  // At 0.2, d0 takes t0 and leaves d1 with t1 at IoU 0: one match where the LAP finds two.
  o.greedy_iou = 0.2;
  const auto loose = associate(contested_table(), o);
  CHECK(loose.instance_for_detection == Ids{3, 0});
  CHECK(loose.matches == 1);
  CHECK(associate(contested_table(), with_rule(ThresholdRule::kReleased)).matches == 2);
}

TEST_CASE("a pair with zero likelihood is never a match", "[policy]") {
  Contingency t;
  t.num_detections = 1;
  t.targets = {5};
  t.joint = {0};
  t.detection_size = {12};
  t.target_size = {30};
  const auto r = associate(t, with_rule(ThresholdRule::kFixed, 0.0));
  CHECK(r.instance_for_detection == Ids{0});
  CHECK(r.new_instances == 1);
}

TEST_CASE("equal candidates reach the paper threshold", "[policy]") {
  // One detection overlapping three targets equally: each normalised value is 1/3 = 1/n.
  Contingency t;
  t.num_detections = 1;
  t.targets = {2, 4, 6};
  t.joint = {1, 1, 1};
  t.detection_size = {3};
  t.target_size = {1, 1, 1};
  const auto r = associate(t, with_rule(ThresholdRule::kPaper));
  CHECK(r.instance_for_detection == Ids{2});
  CHECK(r.threshold[0] == Approx(1.0 / 3.0));
}

TEST_CASE("empty frames and empty maps", "[policy]") {
  Contingency no_targets;
  no_targets.num_detections = 2;
  no_targets.detection_size = {4, 5};
  const auto r = associate(no_targets, with_rule(ThresholdRule::kPaper));
  CHECK(r.instance_for_detection == Ids{0, 0});
  CHECK(r.new_instances == 2);

  Contingency no_detections;
  no_detections.targets = {1, 2};
  no_detections.target_size = {3, 3};
  const auto e = associate(no_detections, with_rule(ThresholdRule::kPaper));
  CHECK(e.instance_for_detection.empty());
  CHECK(e.matches == 0);
  CHECK(e.new_instances == 0);
}

TEST_CASE("Hungarian on Bhattacharyya likelihoods", "[policy]") {
  // Detection 0 lies on target 20's voxels, detection 1 on target 10's; IoU is zero everywhere
  // (voxels not yet labelled), so only the Gaussian fits can pair them.
  auto moments = [](double x0) {
    Moments m;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) m.add(x0 + 0.05 * i, 0.05 * j, 1.0);
    return m;
  };
  Contingency t;
  t.num_detections = 2;
  t.targets = {10, 20};
  t.joint = {0, 0, 0, 0};
  t.detection_size = {16, 16};
  t.target_size = {16, 16};
  t.detection_moments = {moments(1.0), moments(0.0)};
  t.target_moments = {moments(0.0), moments(1.0)};
  AssociationOptions o = with_rule(ThresholdRule::kPaper);
  o.likelihood = Likelihood::kBhattacharyya;
  o.covariance_regulariser = voxel_variance(0.05);
  const auto r = associate(t, o);
  CHECK(r.instance_for_detection == Ids{20, 10});
  CHECK(r.likelihood[0] == Approx(1.0));
  CHECK(r.threshold[0] == Approx(0.5));  // both targets are candidates (exp(-D_B) > 0)

  o.likelihood = Likelihood::kIoU;
  CHECK(associate(t, o).instance_for_detection == Ids{0, 0});
}

TEST_CASE("CLI parsers", "[policy]") {
  CHECK(parse_method("hungarian") == Method::kHungarian);
  CHECK(parse_method("greedy") == Method::kGreedy);
  CHECK(parse_method("lap") == Method::kLap);
  CHECK(parse_threshold("detections").rule == ThresholdRule::kDetections);
  CHECK(parse_likelihood("iou") == Likelihood::kIoU);
  CHECK(parse_likelihood("bhattacharyya") == Likelihood::kBhattacharyya);
  CHECK(parse_threshold("paper").rule == ThresholdRule::kPaper);
  CHECK(parse_threshold("released").rule == ThresholdRule::kReleased);
  const ThresholdChoice fixed = parse_threshold("0.3");
  CHECK(fixed.rule == ThresholdRule::kFixed);
  CHECK(fixed.value == Approx(0.3));
  CHECK(parse_threshold("1").value == 1.0);

  for (const char* bad : {"", "Hungarian", "LAP", "greedy "})
    CHECK_THROWS_AS(parse_method(bad), std::invalid_argument);
  for (const char* bad : {"", "IoU", "bh", "mahalanobis"})
    CHECK_THROWS_AS(parse_likelihood(bad), std::invalid_argument);
  for (const char* bad :
       {"", "Paper", "0.3x", " 0.3", "0x0.4p0", "1.5", "-0.1", "nan", "inf", "1e400", "."})
    CHECK_THROWS_AS(parse_threshold(bad), std::invalid_argument);
  try {
    parse_threshold("fast");
    FAIL("no exception");
  } catch (const std::invalid_argument& e) {
    const std::string message = e.what();
    CHECK(message.find("'fast'") != std::string::npos);
    CHECK(message.find('\n') == std::string::npos);
  }

  CHECK(parse_method(to_string(Method::kGreedy)) == Method::kGreedy);
  CHECK(parse_likelihood(to_string(Likelihood::kBhattacharyya)) == Likelihood::kBhattacharyya);
  CHECK(parse_threshold(to_string(ThresholdRule::kReleased)).rule == ThresholdRule::kReleased);
  CHECK(to_string(ThresholdRule::kFixed) == "fixed");
}
