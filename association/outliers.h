#pragma once
// Outlier rejection of a detection's voxels before association (the paper tried both; off by
// default). Voxels are integer index coordinates; the result marks the voxels to keep, one flag
// per input voxel, and depends only on the set of voxels given.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace pvdb::association {

enum class OutlierFilter { kNone, kDbscan, kGaussian };

struct OutlierOptions {
  OutlierFilter filter = OutlierFilter::kNone;
  int dbscan_min_neighbours = 4;  // core point: at least this many of its 26 neighbours
  int dbscan_min_cluster = 20;    // clusters smaller than this are dropped
  double gaussian_confidence = 0.95;
};

// "none" | "dbscan" | "gaussian"; throws std::invalid_argument otherwise.
OutlierFilter parse_outlier_filter(const std::string& text);
std::string to_string(OutlierFilter filter);

using VoxelCoord = std::array<int, 3>;

// DBSCAN with the 26-neighbourhood as eps (Chebyshev distance 1): a voxel with at least
// `min_neighbours` neighbours is a core point; clusters grow through core points. Keeps the
// voxels of clusters with at least `min_cluster_size` members; noise is dropped.
std::vector<char> dbscan_keep(const std::vector<VoxelCoord>& voxels, int min_neighbours,
                              int min_cluster_size);

// Fits a Gaussian to the voxels and keeps those whose squared Mahalanobis distance is within the
// chi-square quantile of 3 degrees of freedom at `confidence` (0.95 -> 7.815). Fewer than 4
// voxels, or a degenerate fit, keeps everything.
std::vector<char> gaussian_keep(const std::vector<VoxelCoord>& voxels, double confidence);

// The chi-square quantile with 3 degrees of freedom.
double chi_square_3_quantile(double confidence);

}  // namespace pvdb::association
