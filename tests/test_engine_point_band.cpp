// The point front end's band and pass 1 against a brute force over voxels: on random scans (random
// origins, ranges from under one truncation to many leaves, rays along the axes and the leaf
// faces), every voxel whose cube a point's band segment passes through must take that point's
// observation, and no other voxel may change (one update per voxel and frame: the weighted mean
// of its observations, summed in point order); with carving, the segment reaches back
// to the sensor, but only in leaves that existed before the frame or that the point's own band
// reaches.
#include <tbb/global_control.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <tuple>
#include <vector>

#include "engine/point_integrator.h"

using namespace pvdb;
using openvdb::Coord;

namespace {

struct Voxel {
  float tsdf = 0, weight = 0;
};
using Key = std::tuple<int, int, int>;
using DenseMap = std::map<Key, Voxel>;

int leaf_floor(int v) { return static_cast<int>(std::floor(v / 8.0)) * 8; }

// Whether the segment origin + dir * [t0, t1] meets the closed cube of the voxel centred at c.
bool segment_meets_voxel(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t0,
                         double t1, const Eigen::Vector3d& c) {
  for (int a = 0; a < 3 && t0 <= t1; ++a) {
    const double lo = c[a] - 0.5, hi = c[a] + 0.5;
    if (std::abs(dir[a]) < 1e-12) {
      if (origin[a] < lo || origin[a] > hi) return false;
      continue;
    }
    double ta = (lo - origin[a]) / dir[a], tb = (hi - origin[a]) / dir[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1;
}

// One frame the slow obvious way: every point in order, every voxel in its segment's bounding box.
// `allocated` holds the leaves of earlier frames' bands and receives this frame's.
void brute_force_frame(DenseMap& map, std::set<Key>& allocated, const PointFrame& frame, double vs,
                       double trunc, bool carve, PointWeighting weighting, float max_weight) {
  const double trunc_q = trunc / vs;
  const Eigen::Vector3d o = frame.origin / vs;
  std::set<Key> band_leaves;
  DenseMap frame_sums;  // per voxel: sum of w * sdf (in .tsdf) and of w (in .weight)
  struct Seg {
    Eigen::Vector3d dir;
    double range, near, far;
  };
  std::vector<Seg> segs;
  for (const auto& p : frame.points) {
    const Eigen::Vector3d v = p / vs - o;
    Seg s{v.normalized(), v.norm(), std::max(v.norm() - trunc_q, 0.0), v.norm() + trunc_q};
    segs.push_back(s);
  }
  auto for_voxels = [&](const Seg& s, double t0, auto&& visit) {
    const Eigen::Vector3d a = o + s.dir * t0, b = o + s.dir * s.far;
    const Eigen::Vector3d lo = a.cwiseMin(b), hi = a.cwiseMax(b);
    for (int x = static_cast<int>(std::floor(lo.x())) - 1; x <= std::ceil(hi.x()) + 1; ++x)
      for (int y = static_cast<int>(std::floor(lo.y())) - 1; y <= std::ceil(hi.y()) + 1; ++y)
        for (int z = static_cast<int>(std::floor(lo.z())) - 1; z <= std::ceil(hi.z()) + 1; ++z)
          if (segment_meets_voxel(o, s.dir, t0, s.far, Eigen::Vector3d(x, y, z))) visit(x, y, z);
  };
  const float tf = static_cast<float>(trunc), eps = static_cast<float>(vs);
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Seg& s = segs[i];
    const float point_w = frame.weights.empty() ? 1.0f : frame.weights[i];
    // The leaves this point's band [near, far] meets; carving reaches further back only in
    // leaves allocated before this frame.
    std::set<Key> own;
    for_voxels(s, s.near, [&](int x, int y, int z) {
      own.insert({leaf_floor(x), leaf_floor(y), leaf_floor(z)});
    });
    band_leaves.insert(own.begin(), own.end());
    for_voxels(s, carve ? 0.0 : s.near, [&](int x, int y, int z) {
      const Key leaf{leaf_floor(x), leaf_floor(y), leaf_floor(z)};
      if (!own.count(leaf) && !allocated.count(leaf)) return;
      const double along = (Eigen::Vector3d(x, y, z) - o).dot(s.dir);
      const float sdf = static_cast<float>((s.range - along) * vs);
      if (sdf < -tf || (!carve && sdf > tf)) return;
      const float w = point_weight(weighting, sdf, tf, eps) * point_w;
      if (!(w > 0)) return;
      Voxel& sums = frame_sums[{x, y, z}];
      sums.weight += w;
      sums.tsdf += w * std::min(sdf, tf);
    });
  }
  // Each voxel takes the weighted mean of the frame's observations as one update.
  for (const auto& [c, sums] : frame_sums) {
    Voxel& vox = map[c];
    const float w_new = vox.weight + sums.weight;
    vox.tsdf = (vox.tsdf * vox.weight + sums.tsdf) / w_new;
    vox.weight = std::min(w_new, max_weight);
  }
  allocated.insert(band_leaves.begin(), band_leaves.end());
}

// Random points around `origin` (metres): ranges from 0.05 to 6 m, a share of them on rays along
// the axes or with a coordinate on a leaf face, where the walks meet their edge cases.
PointFrame random_frame(std::mt19937& rng, const Eigen::Vector3d& origin, int n, double vs) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0), range(0.05, 6.0);
  std::uniform_int_distribution<int> kind(0, 9);
  PointFrame f;
  f.origin = origin;
  while (static_cast<int>(f.points.size()) < n) {
    Eigen::Vector3d d(unit(rng), unit(rng), unit(rng));
    const int k = kind(rng);
    if (k == 0) d = Eigen::Vector3d::Unit(static_cast<int>(rng() % 3)) * (rng() % 2 ? 1 : -1);
    if (d.norm() < 1e-3) continue;
    Eigen::Vector3d p = origin + d.normalized() * range(rng);
    if (k == 1) p.x() = (std::round(p.x() / vs / 8) * 8 - 0.5) * vs;  // on a leaf face
    if ((p - origin).norm() < 1e-3) continue;
    f.points.push_back(p);
  }
  return f;
}

}  // namespace

TEST_CASE("point band and pass 1 equal a brute force over voxels", "[points][band]") {
  const double vs = 0.1, trunc = 0.3;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    for (bool carve : {false, true}) {
      for (PointWeighting weighting : {PointWeighting::kConstant, PointWeighting::kLinear}) {
        INFO("threads " << threads << " carve " << carve << " linear "
                        << (weighting == PointWeighting::kLinear));
        std::mt19937 rng(17 + threads);
        MapSettings settings;
        settings.voxel_size = vs;
        settings.truncation = trunc;
        settings.with_color = false;
        MapGrids grids = MapGrids::create(settings);
        DenseMap expected;
        std::set<Key> allocated;
        PointIntegrationOptions options;
        options.carve = carve;
        options.weighting = weighting;
        options.max_weight = 7.0f;  // reached by voxels near the first origin
        for (int f = 0; f < 4; ++f) {
          const Eigen::Vector3d origin(0.31 * f - 0.4, 0.17 * f, -0.05 * f + 0.02);
          PointFrame frame = random_frame(rng, origin, 1500, vs);
          if (f % 2 == 1)  // weighted points, as merge_points makes them
            for (std::size_t i = 0; i < frame.points.size(); ++i)
              frame.weights.push_back(static_cast<float>(1 + rng() % 5));
          brute_force_frame(expected, allocated, frame, vs, trunc, carve, weighting,
                            options.max_weight);
          PointBand band;
          point_band(frame, grids, options, band);
          REQUIRE(std::is_sorted(band.origins.begin(), band.origins.end()));
          const std::vector<LeafSet> leaves = grids.touch_leaves(band.origins);
          integrate_points(grids, leaves, band, frame, options, nullptr);
        }
        REQUIRE(grids.tsdf->activeVoxelCount() == expected.size());
        auto tsdf = grids.tsdf->getConstAccessor();
        auto weight = grids.weight->getConstAccessor();
        std::size_t wrong = 0;
        for (const auto& [c, v] : expected) {
          const Coord ijk(std::get<0>(c), std::get<1>(c), std::get<2>(c));
          if (!tsdf.isValueOn(ijk) || std::abs(tsdf.getValue(ijk) - v.tsdf) > 1e-6f ||
              weight.getValue(ijk) != v.weight)
            ++wrong;
        }
        CHECK(wrong == 0);
        CHECK(expected.size() > 20000);
      }
    }
  }
}

TEST_CASE("merge_points makes one point of each voxel and segment, their mean, weighted by count",
          "[points][merge]") {
  const double vs = 0.1;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    // Voxel (10, 0, 0) (x in [0.95, 1.05)) holds three points, two of segment 4 and one of 7;
    // voxel (-3, 2, 1) two of segment 4; voxel (10, 0, 1) one, void. Hand-computed below.
    PointFrame frame;
    frame.points = {{1.00, 0.01, 0.02}, {-0.30, 0.21, 0.12}, {0.96, -0.04, 0.0},
                    {1.04, 0.00, 0.11}, {1.02, 0.03, -0.04}, {-0.32, 0.17, 0.08}};
    std::vector<std::int32_t> segments{4, 4, 7, -1, 4, 4};
    PointMergeScratch scratch;
    merge_points(frame, &segments, vs, scratch);
    // Voxel order (x, then y, then z): (-3, 2, 1), (10, 0, 0) as segment 4 then 7, (10, 0, 1).
    REQUIRE(frame.points.size() == 4);
    REQUIRE(frame.weights == std::vector<float>{2, 2, 1, 1});
    REQUIRE(segments == std::vector<std::int32_t>{4, 4, 7, -1});
    const std::vector<Eigen::Vector3d> expected{
        {-0.31, 0.19, 0.10}, {1.01, 0.02, -0.01}, {0.96, -0.04, 0.0}, {1.04, 0.0, 0.11}};
    for (std::size_t i = 0; i < expected.size(); ++i)
      CHECK((frame.points[i] - expected[i]).norm() < 1e-12);
    // Without segments the points of one voxel merge whatever they show.
    PointFrame plain;
    plain.points = {{1.00, 0.01, 0.02}, {0.96, -0.04, 0.0}, {1.02, 0.03, -0.04}};
    merge_points(plain, nullptr, vs, scratch);
    REQUIRE(plain.points.size() == 1);
    CHECK(plain.weights == std::vector<float>{3});
    CHECK(
        (plain.points[0] - Eigen::Vector3d(0.99333333333333333, 0.0, -0.00666666666666667)).norm() <
        1e-12);
  }
}

TEST_CASE(
    "merge_points: many scattered points keep their sum and count, the same for any thread count",
    "[points][merge]") {
  // 20,000 points in a 2 m cube at 10 cm voxels: groups cross the fixed chunks of the merge.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  PointFrame frame;
  std::vector<std::int32_t> segments;
  for (int i = 0; i < 20000; ++i) {
    frame.points.emplace_back(u(rng), u(rng), 0.3 * u(rng));
    segments.push_back(static_cast<std::int32_t>(rng() % 3) - 1);
  }
  std::map<std::tuple<int, int, int, int>, std::pair<Eigen::Vector3d, int>> groups;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    const Eigen::Vector3d q = frame.points[i] / 0.1;
    auto& g = groups
                  .try_emplace({static_cast<int>(std::floor(q.x() + 0.5)),
                                static_cast<int>(std::floor(q.y() + 0.5)),
                                static_cast<int>(std::floor(q.z() + 0.5)), segments[i]},
                               Eigen::Vector3d::Zero(), 0)
                  .first->second;
    g.first += frame.points[i];
    ++g.second;
  }
  std::vector<PointFrame> results;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    PointFrame f = frame;
    std::vector<std::int32_t> s = segments;
    PointMergeScratch scratch;
    merge_points(f, &s, 0.1, scratch);
    REQUIRE(f.points.size() == groups.size());
    std::size_t matched = 0;
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      const Eigen::Vector3d q = f.points[i] / 0.1;
      const auto it = groups.find({static_cast<int>(std::floor(q.x() + 0.5)),
                                   static_cast<int>(std::floor(q.y() + 0.5)),
                                   static_cast<int>(std::floor(q.z() + 0.5)), s[i]});
      if (it != groups.end() && it->second.second == f.weights[i] &&
          (it->second.first / it->second.second - f.points[i]).norm() < 1e-12)
        ++matched;
    }
    CHECK(matched == groups.size());
    results.push_back(f);
  }
  CHECK(results[0].points == results[1].points);
  CHECK(results[0].weights == results[1].weights);
}
