#include "association/outliers.h"

#include <cmath>
#include <stdexcept>
#include <unordered_map>

#include <Eigen/Dense>

namespace pvdb::association {

namespace {
std::uint64_t key_of(const VoxelCoord& v) {
  auto part = [](int x) { return static_cast<std::uint64_t>(x + (1 << 20)) & 0x1FFFFF; };
  return (part(v[0]) << 42) | (part(v[1]) << 21) | part(v[2]);
}
}  // namespace

std::vector<char> dbscan_keep(const std::vector<VoxelCoord>& voxels, int min_neighbours,
                              int min_cluster_size) {
  const int n = static_cast<int>(voxels.size());
  std::unordered_map<std::uint64_t, int> index;
  index.reserve(voxels.size() * 2);
  for (int i = 0; i < n; ++i) index.emplace(key_of(voxels[i]), i);
  auto neighbours = [&](int i, std::vector<int>& out) {
    out.clear();
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          if (!dx && !dy && !dz) continue;
          auto it = index.find(key_of({voxels[i][0] + dx, voxels[i][1] + dy, voxels[i][2] + dz}));
          if (it != index.end()) out.push_back(it->second);
        }
  };
  std::vector<char> core(n, 0);
  std::vector<int> nb;
  for (int i = 0; i < n; ++i) {
    neighbours(i, nb);
    core[i] = static_cast<int>(nb.size()) >= min_neighbours;
  }
  std::vector<int> cluster(n, -1);
  std::vector<int> sizes;
  for (int seed = 0; seed < n; ++seed) {
    if (!core[seed] || cluster[seed] >= 0) continue;
    const int id = static_cast<int>(sizes.size());
    sizes.push_back(0);
    std::vector<int> stack{seed};
    cluster[seed] = id;
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      ++sizes[id];
      if (!core[i]) continue;  // border points join but do not extend the cluster
      neighbours(i, nb);
      for (int j : nb) {
        if (cluster[j] >= 0) continue;
        cluster[j] = id;
        stack.push_back(j);
      }
    }
  }
  std::vector<char> keep(n, 0);
  for (int i = 0; i < n; ++i) keep[i] = cluster[i] >= 0 && sizes[cluster[i]] >= min_cluster_size;
  return keep;
}

double chi_square_3_quantile(double confidence) {
  if (!(confidence > 0 && confidence < 1)) throw std::invalid_argument("confidence must be in (0, 1)");
  // CDF of chi-square with 3 dof: erf(sqrt(x/2)) - sqrt(2x/pi) exp(-x/2); invert by bisection.
  auto cdf = [](double x) { return std::erf(std::sqrt(x / 2)) - std::sqrt(2 * x / M_PI) * std::exp(-x / 2); };
  double lo = 0, hi = 200;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < confidence ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

std::vector<char> gaussian_keep(const std::vector<VoxelCoord>& voxels, double confidence) {
  const double limit = chi_square_3_quantile(confidence);
  std::vector<char> keep(voxels.size(), 1);
  if (voxels.size() < 4) return keep;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& v : voxels) mean += Eigen::Vector3d(v[0], v[1], v[2]);
  mean /= static_cast<double>(voxels.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& v : voxels) {
    const Eigen::Vector3d d = Eigen::Vector3d(v[0], v[1], v[2]) - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(voxels.size());
  cov += Eigen::Matrix3d::Identity() / 12.0;  // a voxel's own extent: flat sets stay invertible
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(cov);
  if (ldlt.info() != Eigen::Success) return keep;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(voxels[i][0], voxels[i][1], voxels[i][2]) - mean;
    keep[i] = d.dot(ldlt.solve(d)) <= limit;
  }
  return keep;
}

OutlierFilter parse_outlier_filter(const std::string& text) {
  if (text == "none") return OutlierFilter::kNone;
  if (text == "dbscan") return OutlierFilter::kDbscan;
  if (text == "gaussian") return OutlierFilter::kGaussian;
  throw std::invalid_argument("--outliers must be none, dbscan or gaussian, not '" + text + "'");
}

std::string to_string(OutlierFilter filter) {
  switch (filter) {
    case OutlierFilter::kNone: return "none";
    case OutlierFilter::kDbscan: return "dbscan";
    case OutlierFilter::kGaussian: return "gaussian";
  }
  return "?";
}

}  // namespace pvdb::association
