#pragma once
// PanopticFusion's greedy association, the baseline the LAP is compared with. A pure function:
// ties are broken by index, so the same scores always give the same matches.
#include <cstdint>
#include <vector>

namespace pvdb::association {

// scores: rows x cols row-major (IoU in PanopticFusion); row_size: each row's size N_d.
// Rows are visited by decreasing size (equal sizes: lower index first); each takes the unused
// column of highest score (equal scores: lower index) if that score is > threshold, otherwise it
// stays unmatched. Returns each row's column or -1; no column is used twice. O(rows * cols).
// Throws std::invalid_argument on a size mismatch.
std::vector<int> greedy_assignment(const std::vector<double>& scores, int rows, int cols,
                                   const std::vector<std::int64_t>& row_size, double threshold);

}  // namespace pvdb::association
