// PanopticFusion's greedy baseline: size order, best remaining target, strict threshold.
#include <catch2/catch.hpp>
#include <stdexcept>
#include <vector>

#include "association/greedy.h"

using pvdb::association::greedy_assignment;

TEST_CASE("greedy visits detections by decreasing size", "[greedy]") {
  // One target wanted by both; detection 1 is larger, so it takes the target despite its lower IoU.
  REQUIRE(greedy_assignment({0.5, 0.4}, 2, 1, {5, 9}, 0.25) == std::vector<int>{-1, 0});
  // Equal sizes: the lower index goes first.
  REQUIRE(greedy_assignment({0.4, 0.5}, 2, 1, {7, 7}, 0.25) == std::vector<int>{0, -1});
}

TEST_CASE("greedy takes the best remaining target above the threshold", "[greedy]") {
  const std::vector<double> iou = {0.6, 0.5,  //
                                   0.5, 0.3};
  // Row 0 (size 10) takes column 0; row 1 is left with column 1 at 0.3 > 0.25.
  REQUIRE(greedy_assignment(iou, 2, 2, {10, 4}, 0.25) == std::vector<int>{0, 1});
  // With threshold 0.3 the remaining 0.3 is not strictly greater: row 1 stays unmatched.
  REQUIRE(greedy_assignment(iou, 2, 2, {10, 4}, 0.3) == std::vector<int>{0, -1});
  // Row 1 first (larger): it takes column 0 (0.5 > 0.3), row 0 then takes column 1.
  REQUIRE(greedy_assignment(iou, 2, 2, {4, 10}, 0.25) == std::vector<int>{1, 0});
  // Equal scores pick the lower column.
  REQUIRE(greedy_assignment({0.5, 0.5}, 1, 2, {1}, 0.25) == std::vector<int>{0});
}

TEST_CASE("greedy edge cases", "[greedy]") {
  REQUIRE(greedy_assignment({}, 2, 0, {3, 4}, 0.25) == std::vector<int>{-1, -1});
  REQUIRE(greedy_assignment({}, 0, 3, {}, 0.25).empty());
  REQUIRE_THROWS_AS(greedy_assignment({0.5}, 1, 1, {}, 0.25), std::invalid_argument);
}
