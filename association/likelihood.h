#pragma once
// Match likelihoods between a frame's detections (rows) and the map's visible instances
// (columns), computed from a Contingency in O(D * T). Pure functions; an inconsistent table is
// a std::invalid_argument, not a wrong matrix.
#include <Eigen/Core>
#include <vector>

#include "association/contingency.h"

namespace pvdb::association {

// A dense rows x cols matrix, row-major.
struct Matrix {
  int rows = 0;
  int cols = 0;
  std::vector<double> values;
  double operator()(int r, int c) const { return values[static_cast<std::size_t>(r) * cols + c]; }
};

// IoU[d,t] = C[d,t] / (N_d + M_t - C[d,t]) over the visible voxels; 0 where the union is empty.
// Throws std::invalid_argument when check(table) fails.
Matrix iou_matrix(const Contingency& table);

// Gaussian fit of a voxel set: mean, and population covariance plus `regulariser` (m^2) on the
// diagonal, so that planar, linear or single-voxel sets still have an invertible covariance.
struct Gaussian {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
};
// Throws std::invalid_argument when moments.count <= 0 or regulariser <= 0.
Gaussian fit_gaussian(const Moments& moments, double regulariser);

// The variance of a uniform distribution over one voxel of edge `voxel_size` (s^2 / 12): the
// natural regulariser, the spread a single voxel stands for along each axis.
constexpr double voxel_variance(double voxel_size) { return voxel_size * voxel_size / 12.0; }

// D_B = 1/8 dm^T S^-1 dm + 1/2 ln(det S / sqrt(det S_a det S_b)), S = (S_a + S_b) / 2, dm the
// difference of means. Both covariances must be symmetric positive definite.
double bhattacharyya_distance(const Gaussian& a, const Gaussian& b);
// exp(-D_B), in (0, 1]; 1 for identical Gaussians.
double bhattacharyya_coefficient(const Gaussian& a, const Gaussian& b);

// exp(-D_B) between the Gaussian fits of each detection's and each target's voxel moments; 0 where
// either side has no voxels. Throws std::invalid_argument when check(table) fails or the moment
// vectors are empty while D and T are not.
Matrix bhattacharyya_matrix(const Contingency& table, double regulariser);

// Each row divided by its sum, a distribution over that detection's candidates (the targets with
// a non-zero likelihood); a row without candidates stays all zero.
Matrix normalise_rows(const Matrix& likelihood);

// Number of non-zero entries in row r: that detection's candidate targets.
int candidate_count(const Matrix& likelihood, int r);

}  // namespace pvdb::association
