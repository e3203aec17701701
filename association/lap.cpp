#include "association/lap.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace pvdb::association {
namespace {

// Minimum-cost assignment of every row of an n x m cost matrix (n <= m, costs >= 0) to a distinct
// column. Rows are inserted one at a time; each insertion is a Dijkstra search over reduced costs
// cost - u[row] - v[col] (kept non-negative by the potentials) that ends at the first free column
// reached. Returns the column of each row.
std::vector<int> min_cost_rows_into_columns(const std::vector<double>& cost, int n, int m) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> u(n, 0.0), v(m, 0.0);
  std::vector<int> row_of_col(m, -1), col_of_row(n, -1);
  std::vector<double> dist(m);    // shortest reduced path length to each column
  std::vector<int> previous(m);   // the row from which each column was reached
  std::vector<char> done_col(m);  // columns whose distance is final
  std::vector<int> visited_rows;  // rows reached in this search (their u changes)
  std::vector<int> done_order;    // final columns in the order they were fixed

  for (int start = 0; start < n; ++start) {
    std::fill(dist.begin(), dist.end(), inf);
    std::fill(done_col.begin(), done_col.end(), 0);
    visited_rows.assign(1, start);
    done_order.clear();
    int row = start;
    double reached = 0.0;  // distance of the last column fixed
    int sink = -1;
    while (sink < 0) {
      int best = -1;
      double best_dist = inf;
      for (int j = 0; j < m; ++j) {
        if (done_col[j]) continue;
        const double r = reached + cost[static_cast<std::size_t>(row) * m + j] - u[row] - v[j];
        if (r < dist[j]) {
          dist[j] = r;
          previous[j] = row;
        }
        // Among equal distances prefer a free column (it ends the search), then the lowest index.
        if (dist[j] < best_dist ||
            (dist[j] == best_dist && row_of_col[j] < 0 && row_of_col[best] >= 0)) {
          best_dist = dist[j];
          best = j;
        }
      }
      done_col[best] = 1;
      done_order.push_back(best);
      reached = best_dist;
      if (row_of_col[best] < 0) {
        sink = best;
      } else {
        row = row_of_col[best];
        visited_rows.push_back(row);
      }
    }
    // Potentials: every fixed column j moves by (reached - dist[j]); rows follow their columns.
    u[start] += reached;
    for (std::size_t k = 1; k < visited_rows.size(); ++k) {
      const int i = visited_rows[k];
      u[i] += reached - dist[col_of_row[i]];
    }
    for (int j : done_order) v[j] -= reached - dist[j];
    // Flip the alternating path from the sink back to the start row.
    for (int j = sink;;) {
      const int i = previous[j];
      row_of_col[j] = i;
      std::swap(col_of_row[i], j);
      if (i == start) break;
    }
  }
  return col_of_row;
}

}  // namespace

std::vector<int> solve_assignment_max(const std::vector<double>& weights, int rows, int cols) {
  if (rows < 0 || cols < 0) throw std::invalid_argument("assignment: negative matrix size");
  if (weights.size() != static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols))
    throw std::invalid_argument("assignment: weights size is not rows x cols");
  for (double w : weights)
    if (!std::isfinite(w)) throw std::invalid_argument("assignment: NaN or infinite weight");
  std::vector<int> result(rows, -1);
  if (rows == 0 || cols == 0) return result;

  // Solve with the shorter side as rows; cost = max - weight turns maximisation into a
  // non-negative minimisation with the same optimal matchings (every short-side row is matched).
  const bool transpose = rows > cols;
  const int n = transpose ? cols : rows;
  const int m = transpose ? rows : cols;
  const double top = *std::max_element(weights.begin(), weights.end());
  std::vector<double> cost(weights.size());
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const std::size_t from = static_cast<std::size_t>(r) * cols + c;
      const std::size_t to = transpose ? static_cast<std::size_t>(c) * m + r : from;
      cost[to] = top - weights[from];
    }
  const std::vector<int> matched = min_cost_rows_into_columns(cost, n, m);
  if (!transpose) return matched;
  for (int c = 0; c < cols; ++c) result[matched[c]] = c;
  return result;
}

double assignment_weight(const std::vector<double>& weights, int cols,
                         const std::vector<int>& assignment) {
  double total = 0.0;
  for (std::size_t r = 0; r < assignment.size(); ++r)
    if (assignment[r] >= 0) total += weights[r * static_cast<std::size_t>(cols) + assignment[r]];
  return total;
}

}  // namespace pvdb::association
