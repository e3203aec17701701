#include "association/greedy.h"

#include <algorithm>
#include <numeric>
#include <stdexcept>

namespace pvdb::association {

std::vector<int> greedy_assignment(const std::vector<double>& scores, int rows, int cols,
                                   const std::vector<std::int64_t>& row_size, double threshold) {
  if (rows < 0 || cols < 0 ||
      scores.size() != static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols) ||
      row_size.size() != static_cast<std::size_t>(rows))
    throw std::invalid_argument("greedy assignment: matrix or size vector of the wrong size");
  std::vector<int> order(rows);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return row_size[a] > row_size[b]; });
  std::vector<int> result(rows, -1);
  std::vector<char> used(cols, 0);
  for (int r : order) {
    int best = -1;
    for (int c = 0; c < cols; ++c) {
      if (used[c]) continue;
      const double s = scores[static_cast<std::size_t>(r) * cols + c];
      if (best < 0 || s > scores[static_cast<std::size_t>(r) * cols + best]) best = c;
    }
    if (best >= 0 && scores[static_cast<std::size_t>(r) * cols + best] > threshold) {
      result[r] = best;
      used[best] = 1;
    }
  }
  return result;
}

}  // namespace pvdb::association
