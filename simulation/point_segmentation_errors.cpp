#include "simulation/point_segmentation_errors.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <set>

#include "simulation/street_scene.h"

namespace pvdb::sim {

namespace {

int confusable_thing(int c) {
  switch (c) {
    case kitti::kCar:
      return kitti::kTruck;
    case kitti::kTruck:
      return kitti::kCar;
    case kitti::kBicycle:
      return kitti::kMotorcycle;
    case kitti::kMotorcycle:
      return kitti::kBicycle;
    case kitti::kPerson:
      return kitti::kBicyclist;
    case kitti::kBicyclist:
      return kitti::kPerson;
    default:
      return c;
  }
}

int confusable_stuff(int c) {
  switch (c) {
    case kitti::kRoad:
      return kitti::kSidewalk;
    case kitti::kSidewalk:
      return kitti::kRoad;
    case kitti::kTerrain:
      return kitti::kVegetation;
    case kitti::kVegetation:
      return kitti::kTerrain;
    case kitti::kBuilding:
      return kitti::kFence;
    case kitti::kFence:
      return kitti::kBuilding;
    case kitti::kPole:
      return kitti::kTrunk;
    case kitti::kTrunk:
      return kitti::kPole;
    default:
      return c;
  }
}

int find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

std::vector<std::uint32_t> predict_point_labels(const std::vector<Eigen::Vector3f>& points,
                                                const std::vector<int>& semantic,
                                                const std::vector<int>& object, double s,
                                                Rng& rng) {
  const std::size_t n = points.size();
  // Thing objects of this scan (sorted by id), their points and bounds.
  std::map<int, int> index_of;
  for (std::size_t i = 0; i < n; ++i)
    if (object[i] > 0 && kitti::is_thing(semantic[i])) index_of.emplace(object[i], 0);
  int count = 0;
  for (auto& [id, k] : index_of) k = count++;
  std::vector<std::vector<std::uint32_t>> members(count);
  std::vector<int> cls(count, 0);
  std::vector<Eigen::AlignedBox3f> box(count);
  for (std::size_t i = 0; i < n; ++i) {
    if (object[i] <= 0 || !kitti::is_thing(semantic[i])) continue;
    const int k = index_of.at(object[i]);
    members[k].push_back(static_cast<std::uint32_t>(i));
    cls[k] = semantic[i];
    box[k].extend(points[i]);
  }
  // Merges of nearby same-class objects (pairs in id order).
  std::vector<int> parent(count);
  std::iota(parent.begin(), parent.end(), 0);
  for (int a = 0; a < count; ++a)
    for (int b = a + 1; b < count; ++b) {
      if (cls[a] != cls[b]) continue;
      const Eigen::Vector3f gap =
          (box[a].min() - box[b].max()).cwiseMax(box[b].min() - box[a].max()).cwiseMax(0.0f);
      if (gap.norm() < 0.5f && rng.chance(0.4 * s)) parent[find(parent, a)] = find(parent, b);
    }
  // Per merged segment (visited by its root's index): miss, class, split.
  std::vector<std::uint32_t> out(n, 0);
  std::set<std::uint32_t> used;
  auto fresh_id = [&]() {
    std::uint32_t id;
    do {
      id = rng.bits() & 0xFFFFu;
    } while (id == 0 || used.count(id));
    used.insert(id);
    return id;
  };
  std::vector<std::vector<std::uint32_t>> segment(count);
  for (int k = 0; k < count; ++k) {
    auto& dst = segment[find(parent, k)];
    dst.insert(dst.end(), members[k].begin(), members[k].end());
  }
  for (int k = 0; k < count; ++k) {
    std::vector<std::uint32_t>& pts = segment[k];
    if (pts.empty()) continue;
    std::sort(pts.begin(), pts.end());
    const double size = static_cast<double>(pts.size());
    const bool missed = rng.chance(s * (0.05 + 0.6 * std::exp(-size / 150.0)));
    const bool swapped = rng.chance(0.12 * s);
    const bool split = rng.chance(0.15 * s) && size >= 150;
    if (missed) continue;  // unlabelled (0)
    const std::uint32_t c = static_cast<std::uint32_t>(swapped ? confusable_thing(cls[k]) : cls[k]);
    const std::uint32_t first = fresh_id();
    if (!split) {
      for (std::uint32_t i : pts) out[i] = c | first << 16;
      continue;
    }
    // Split across the major horizontal axis, through the centroid.
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (std::uint32_t i : pts) mean += points[i].head<2>().cast<double>();
    mean /= size;
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    for (std::uint32_t i : pts) {
      const Eigen::Vector2d d = points[i].head<2>().cast<double>() - mean;
      cov += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
    const Eigen::Vector2d axis = eig.eigenvectors().col(1);
    const std::uint32_t second = fresh_id();
    for (std::uint32_t i : pts) {
      const bool far = (points[i].head<2>().cast<double>() - mean).dot(axis) > 0;
      out[i] = c | (far ? second : first) << 16;
    }
  }
  // Stuff: per-point confusions.
  const double p_stuff = 0.04 * s;
  for (std::size_t i = 0; i < n; ++i) {
    if (kitti::is_thing(semantic[i])) continue;
    const bool swap = p_stuff > 0 && rng.chance(p_stuff);
    out[i] = static_cast<std::uint32_t>(swap ? confusable_stuff(semantic[i]) : semantic[i]);
  }
  return out;
}

}  // namespace pvdb::sim
