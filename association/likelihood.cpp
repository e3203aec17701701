#include "association/likelihood.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <stdexcept>

namespace pvdb::association {

Matrix iou_matrix(const Contingency& table) {
  check(table);
  Matrix iou{table.num_detections, static_cast<int>(table.targets.size()), {}};
  iou.values.resize(table.joint.size(), 0.0);
  for (int d = 0; d < iou.rows; ++d)
    for (int t = 0; t < iou.cols; ++t) {
      const std::int64_t joint = table.at(d, t);
      const std::int64_t uni = table.detection_size[d] + table.target_size[t] - joint;
      if (uni > 0)
        iou.values[static_cast<std::size_t>(d) * iou.cols + t] =
            static_cast<double>(joint) / static_cast<double>(uni);
    }
  return iou;
}

Gaussian fit_gaussian(const Moments& moments, double regulariser) {
  if (!(moments.count > 0)) throw std::invalid_argument("Gaussian fit: empty voxel set");
  if (!(regulariser > 0)) throw std::invalid_argument("Gaussian fit: regulariser must be > 0");
  Gaussian g;
  const double n = moments.count;
  g.mean = Eigen::Vector3d(moments.sum[0], moments.sum[1], moments.sum[2]) / n;
  const auto& s = moments.sum_outer;
  Eigen::Matrix3d second;
  second << s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5];
  g.covariance = second / n - g.mean * g.mean.transpose();
  g.covariance.diagonal().array() += regulariser;
  return g;
}

namespace {

// ln det of a symmetric positive definite matrix through its Cholesky factor.
double log_det(const Eigen::LLT<Eigen::Matrix3d>& llt) {
  return 2.0 * llt.matrixLLT().diagonal().array().log().sum();
}

Eigen::LLT<Eigen::Matrix3d> factor(const Eigen::Matrix3d& covariance) {
  Eigen::LLT<Eigen::Matrix3d> llt(covariance);
  if (llt.info() != Eigen::Success)
    throw std::invalid_argument("Bhattacharyya: covariance is not positive definite");
  return llt;
}

}  // namespace

double bhattacharyya_distance(const Gaussian& a, const Gaussian& b) {
  const auto la = factor(a.covariance);
  const auto lb = factor(b.covariance);
  const auto lm = factor(0.5 * (a.covariance + b.covariance));
  const Eigen::Vector3d dm = a.mean - b.mean;
  const double mahalanobis = dm.dot(lm.solve(dm));
  return 0.125 * mahalanobis + 0.5 * (log_det(lm) - 0.5 * (log_det(la) + log_det(lb)));
}

double bhattacharyya_coefficient(const Gaussian& a, const Gaussian& b) {
  return std::exp(-bhattacharyya_distance(a, b));
}

Matrix bhattacharyya_matrix(const Contingency& table, double regulariser) {
  check(table);
  Matrix out{table.num_detections, static_cast<int>(table.targets.size()), {}};
  out.values.resize(table.joint.size(), 0.0);
  if (out.rows == 0 || out.cols == 0) return out;
  if (table.detection_moments.empty())
    throw std::invalid_argument("Bhattacharyya likelihood: the table carries no voxel moments");
  std::vector<Gaussian> targets(out.cols);
  for (int t = 0; t < out.cols; ++t)
    if (table.target_moments[t].count > 0)
      targets[t] = fit_gaussian(table.target_moments[t], regulariser);
  for (int d = 0; d < out.rows; ++d) {
    if (!(table.detection_moments[d].count > 0)) continue;
    const Gaussian detection = fit_gaussian(table.detection_moments[d], regulariser);
    for (int t = 0; t < out.cols; ++t)
      if (table.target_moments[t].count > 0)
        out.values[static_cast<std::size_t>(d) * out.cols + t] =
            bhattacharyya_coefficient(detection, targets[t]);
  }
  return out;
}

Matrix normalise_rows(const Matrix& likelihood) {
  Matrix out = likelihood;
  for (int r = 0; r < out.rows; ++r) {
    double sum = 0.0;
    for (int c = 0; c < out.cols; ++c) sum += likelihood(r, c);
    if (sum <= 0) continue;
    for (int c = 0; c < out.cols; ++c)
      out.values[static_cast<std::size_t>(r) * out.cols + c] /= sum;
  }
  return out;
}

int candidate_count(const Matrix& likelihood, int r) {
  int n = 0;
  for (int c = 0; c < likelihood.cols; ++c) n += likelihood(r, c) != 0.0;
  return n;
}

}  // namespace pvdb::association
