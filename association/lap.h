#pragma once
// Exact rectangular linear assignment: maximise the total weight of a matching of rows to columns.
#include <vector>

namespace pvdb::association {

// weights: rows x cols, row-major. Returns, for each row, its column, or -1 for a row left out.
// Exactly min(rows, cols) rows are assigned, to distinct columns, with the largest possible sum
// (so when rows > cols, rows - cols rows get -1). For non-negative weights this is the optimum of
// the square problem zero-padded with dummy rows/columns, where a dummy partner reads as -1.
// Deterministic: the same matrix gives the same answer; a constant matrix gives row i -> column i.
// Shortest augmenting paths with dual potentials (Jonker-Volgenant / Crouse 2016),
// O(min^2 * max) time for min = min(rows, cols), max = max(rows, cols).
// Throws std::invalid_argument on negative sizes, a size mismatch, or a NaN/infinite weight.
std::vector<int> solve_assignment_max(const std::vector<double>& weights, int rows, int cols);

// Sum of weights over the assigned pairs of `assignment` (as returned above).
double assignment_weight(const std::vector<double>& weights, int cols,
                         const std::vector<int>& assignment);

}  // namespace pvdb::association
