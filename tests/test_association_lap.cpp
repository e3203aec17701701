// The rectangular LAP against brute force over every injection, plus edge cases and ties.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "association/lap.h"

using pvdb::association::assignment_weight;
using pvdb::association::solve_assignment_max;

namespace {

// The best total over all injections of the shorter side into the longer side.
double brute_force_max(const std::vector<double>& w, int rows, int cols) {
  if (rows == 0 || cols == 0) return 0.0;
  const bool by_rows = rows <= cols;
  const int n = by_rows ? rows : cols;
  const int m = by_rows ? cols : rows;
  std::vector<char> used(m, 0);
  double best = -std::numeric_limits<double>::infinity();
  std::function<void(int, double)> place = [&](int k, double total) {
    if (k == n) {
      best = std::max(best, total);
      return;
    }
    for (int j = 0; j < m; ++j) {
      if (used[j]) continue;
      used[j] = 1;
      place(k + 1, total + (by_rows ? w[k * cols + j] : w[j * cols + k]));
      used[j] = 0;
    }
  };
  place(0, 0.0);
  return best;
}

// The square problem zero-padded to max(rows, cols), brute-forced over all permutations.
double padded_square_max(const std::vector<double>& w, int rows, int cols) {
  const int n = std::max(rows, cols);
  std::vector<double> square(static_cast<std::size_t>(n) * n, 0.0);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) square[r * n + c] = w[r * cols + c];
  return brute_force_max(square, n, n);
}

// Column per row is a valid rectangular assignment: distinct columns, min(rows, cols) assigned.
void require_valid(const std::vector<int>& a, int rows, int cols) {
  REQUIRE(static_cast<int>(a.size()) == rows);
  std::vector<char> used(cols, 0);
  int assigned = 0;
  for (int c : a) {
    if (c < 0) {
      REQUIRE(c == -1);
      continue;
    }
    REQUIRE(c < cols);
    REQUIRE_FALSE(used[c]);
    used[c] = 1;
    ++assigned;
  }
  REQUIRE(assigned == std::min(rows, cols));
}

enum class Kind { kUniform, kSmallIntegers, kSparse, kEqualRows, kConstant };

std::vector<double> random_matrix(std::mt19937& rng, int rows, int cols, Kind kind) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::uniform_int_distribution<int> small(0, 3);
  std::vector<double> w(static_cast<std::size_t>(rows) * cols);
  const double constant = small(rng);
  for (int r = 0; r < rows; ++r) {
    const double row_value = uniform(rng);
    for (int c = 0; c < cols; ++c) {
      double& x = w[r * cols + c];
      switch (kind) {
        case Kind::kUniform:
          x = uniform(rng);
          break;
        case Kind::kSmallIntegers:
          x = small(rng);
          break;
        case Kind::kSparse:
          x = uniform(rng) < 0.7 ? 0.0 : uniform(rng);
          break;
        case Kind::kEqualRows:
          x = (r % 2 == 0) ? row_value : uniform(rng);
          break;
        case Kind::kConstant:
          x = constant;
          break;
      }
    }
  }
  return w;
}

}  // namespace

TEST_CASE("LAP matches brute force on random rectangular matrices up to 7x7", "[lap]") {
  const Kind kinds[] = {Kind::kUniform, Kind::kSmallIntegers, Kind::kSparse, Kind::kEqualRows,
                        Kind::kConstant};
  int checked = 0;
  for (unsigned seed = 0; seed < 400; ++seed) {
    std::mt19937 rng(seed);
    const int rows = std::uniform_int_distribution<int>(0, 7)(rng);
    const int cols = std::uniform_int_distribution<int>(0, 7)(rng);
    const Kind kind = kinds[seed % 5];
    const std::vector<double> w = random_matrix(rng, rows, cols, kind);
    INFO("seed " << seed << " size " << rows << "x" << cols << " kind " << static_cast<int>(kind));
    const std::vector<int> a = solve_assignment_max(w, rows, cols);
    require_valid(a, rows, cols);
    const double got = assignment_weight(w, cols, a);
    REQUIRE(got == Approx(brute_force_max(w, rows, cols)).margin(1e-12));
    // All weights are >= 0 here, so this is also the paper's zero-padded square optimum.
    REQUIRE(got == Approx(padded_square_max(w, rows, cols)).margin(1e-12));
    // Same input, same answer.
    REQUIRE(solve_assignment_max(w, rows, cols) == a);
    ++checked;
  }
  REQUIRE(checked == 400);
}

TEST_CASE("LAP handles negative weights exactly like the rectangular problem", "[lap]") {
  // Rectangular semantics: all min(rows, cols) rows are assigned even when that costs.
  for (unsigned seed = 0; seed < 100; ++seed) {
    std::mt19937 rng(1000 + seed);
    std::uniform_real_distribution<double> value(-5.0, 5.0);
    const int rows = std::uniform_int_distribution<int>(1, 6)(rng);
    const int cols = std::uniform_int_distribution<int>(1, 6)(rng);
    std::vector<double> w(rows * cols);
    for (double& x : w) x = value(rng);
    const auto a = solve_assignment_max(w, rows, cols);
    require_valid(a, rows, cols);
    REQUIRE(assignment_weight(w, cols, a) == Approx(brute_force_max(w, rows, cols)).margin(1e-12));
  }
}

TEST_CASE("LAP edge shapes", "[lap]") {
  SECTION("0xN and Nx0 and 0x0") {
    REQUIRE(solve_assignment_max({}, 0, 5).empty());
    REQUIRE(solve_assignment_max({}, 3, 0) == std::vector<int>{-1, -1, -1});
    REQUIRE(solve_assignment_max({}, 0, 0).empty());
  }
  SECTION("1xN takes the largest column, the first one on ties") {
    REQUIRE(solve_assignment_max({0.1, 0.7, 0.3, 0.7}, 1, 4) == std::vector<int>{1});
  }
  SECTION("Nx1 gives the column to the largest row") {
    REQUIRE(solve_assignment_max({0.2, 0.9, 0.4}, 3, 1) == std::vector<int>{-1, 0, -1});
  }
  SECTION("a constant matrix gives the identity") {
    REQUIRE(solve_assignment_max(std::vector<double>(12, 2.0), 3, 4) == std::vector<int>{0, 1, 2});
    REQUIRE(solve_assignment_max(std::vector<double>(12, 2.0), 4, 3) ==
            std::vector<int>{0, 1, 2, -1});
  }
}

TEST_CASE("LAP beats greedy where greedy is suboptimal", "[lap]") {
  // Greedy picks 0.6 first and leaves row 1 with 0.0 (total 0.6); the optimum is 0.5 + 0.5.
  const std::vector<double> w = {0.6, 0.5,  //
                                 0.5, 0.0};
  const auto a = solve_assignment_max(w, 2, 2);
  REQUIRE(a == std::vector<int>{1, 0});
  REQUIRE(assignment_weight(w, 2, a) == Approx(1.0));
}

TEST_CASE("LAP rejects bad input", "[lap]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  REQUIRE_THROWS_AS(solve_assignment_max({1.0, nan}, 1, 2), std::invalid_argument);
  REQUIRE_THROWS_AS(solve_assignment_max({1.0, inf}, 2, 1), std::invalid_argument);
  REQUIRE_THROWS_AS(solve_assignment_max({1.0, -inf}, 1, 2), std::invalid_argument);
  REQUIRE_THROWS_AS(solve_assignment_max({1.0, 2.0, 3.0}, 2, 2), std::invalid_argument);
  REQUIRE_THROWS_AS(solve_assignment_max({}, -1, 0), std::invalid_argument);
}
