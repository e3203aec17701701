// band_leaf_origins against a brute force over voxels: on random depth images (random and tilted
// poses, depth edges, holes, speckle, depths nearer than the truncation) and on real 7-Scenes
// frames, the band must hold every leaf that pass 1 updates, and not many more.
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "engine/column_projection.h"
#include "engine/integrator.h"
#include "io/sequence.h"

using namespace pvdb;
using openvdb::Coord;

namespace {

int floor_div(int a, int b) { return static_cast<int>(std::floor(static_cast<double>(a) / b)); }

// Origins of the leaves holding a voxel that pass 1 updates (no carving), the slow obvious way:
// every voxel centre in the bounding box of the view frustum, projected on its own with pass 1's
// rule and arithmetic (VoxelProjection; in front, onto a valid pixel, |depth - voxel depth| <=
// truncation).
std::vector<Coord> brute_force_band(const DepthFrame& f, double vs, double truncation) {
  float far = 0;
  for (int v = 0; v < f.depth.rows; ++v)
    for (int u = 0; u < f.depth.cols; ++u) {
      const float d = f.depth.at<float>(v, u);
      if (d > 0) far = std::max(far, d);
    }
  if (far == 0) return {};
  const float trunc = static_cast<float>(truncation);
  const Eigen::Matrix3d R = f.camera_to_world.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = f.camera_to_world.topRightCorner<3, 1>();
  const double z_far = far + truncation + vs;
  Eigen::Vector3d lo = t, hi = t;
  for (double u : {-1.0, f.depth.cols + 0.0})
    for (double v : {-1.0, f.depth.rows + 0.0}) {
      const Eigen::Vector3d p = t + R * Eigen::Vector3d((u - f.k.cx) / f.k.fx * z_far,
                                                        (v - f.k.cy) / f.k.fy * z_far, z_far);
      lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
    }
  const Coord first(floor_div(static_cast<int>(std::floor(lo.x() / vs)) - 1, 8),
                    floor_div(static_cast<int>(std::floor(lo.y() / vs)) - 1, 8),
                    floor_div(static_cast<int>(std::floor(lo.z() / vs)) - 1, 8));
  const Coord last(floor_div(static_cast<int>(std::ceil(hi.x() / vs)) + 1, 8),
                   floor_div(static_cast<int>(std::ceil(hi.y() / vs)) + 1, 8),
                   floor_div(static_cast<int>(std::ceil(hi.z() / vs)) + 1, 8));
  const detail::VoxelProjection projection(f.camera_to_world, vs, f.k);
  auto updated = [&](int i, int j, int k) {
    const int ox = 8 * floor_div(i, 8), oy = 8 * floor_div(j, 8), oz = 8 * floor_div(k, 8);
    float fu, fv;
    const float z =
        projection.column(projection.leaf_base(ox, oy, oz), i - ox, j - oy).project(k - oz, fu, fv);
    if (z <= 1e-6f) return false;
    if (!(fu >= -0.5f && fu < f.depth.cols - 0.5f && fv >= -0.5f && fv < f.depth.rows - 0.5f))
      return false;
    const float d = f.depth.at<float>(static_cast<int>(fv + 0.5f), static_cast<int>(fu + 0.5f));
    if (!(d > 0)) return false;
    const float sdf = d - z;
    return sdf >= -trunc && sdf <= trunc;
  };
  std::vector<Coord> out;  // sorted like band_leaf_origins: by x, then y, then z
  for (int x = first.x(); x <= last.x(); ++x)
    for (int y = first.y(); y <= last.y(); ++y)
      for (int z = first.z(); z <= last.z(); ++z) {
        bool hit = false;
        for (int n = 0; n < 512 && !hit; ++n)
          hit = updated(8 * x + (n >> 6), 8 * y + ((n >> 3) & 7), 8 * z + (n & 7));
        if (hit) out.emplace_back(8 * x, 8 * y, 8 * z);
      }
  return out;
}

MapGrids empty_map(double vs, double truncation) {
  MapSettings s;
  s.voxel_size = vs;
  s.truncation = truncation;
  s.with_color = false;
  return MapGrids::create(s);
}

// The leaves of the band that pass 1 updates; checks on the way that pass 1 restricted to the
// band's boxes gives the same values.
std::vector<Coord> integrated_leaves(const DepthFrame& f, double vs, double truncation,
                                     const BandLeaves& band) {
  MapGrids all = empty_map(vs, truncation), masked = empty_map(vs, truncation);
  const std::vector<LeafSet> leaves = all.touch_leaves(band.origins),
                             masked_leaves = masked.touch_leaves(band.origins);
  integrate_depth(all, leaves, f, IntegrationOptions{}, nullptr);
  integrate_depth(masked, masked_leaves, f, IntegrationOptions{}, nullptr, &band.boxes);
  std::vector<Coord> out;
  std::size_t differing = 0;
  for (std::size_t i = 0; i < leaves.size(); ++i) {
    if (!leaves[i].tsdf->isEmpty()) out.push_back(leaves[i].tsdf->origin());
    const bool same =
        leaves[i].tsdf->getValueMask() == masked_leaves[i].tsdf->getValueMask() &&
        std::equal(leaves[i].tsdf->buffer().data(), leaves[i].tsdf->buffer().data() + 512,
                   masked_leaves[i].tsdf->buffer().data()) &&
        std::equal(leaves[i].weight->buffer().data(), leaves[i].weight->buffer().data() + 512,
                   masked_leaves[i].weight->buffer().data());
    differing += same ? 0 : 1;
  }
  CHECK(differing == 0);
  return out;
}

struct Comparison {
  std::size_t fast = 0, brute = 0;
};

// Checks the band of one frame against the brute force and against what pass 1 updates.
Comparison compare_band(const DepthFrame& f, double vs, double truncation) {
  const MapGrids grids = empty_map(vs, truncation);
  const BandLeaves band = find_band(f, grids, IntegrationOptions{});
  const std::vector<Coord>& fast = band.origins;
  REQUIRE(band.boxes.size() == fast.size());
  REQUIRE(std::is_sorted(fast.begin(), fast.end()));
  REQUIRE(std::adjacent_find(fast.begin(), fast.end()) == fast.end());
  const std::vector<Coord> brute = brute_force_band(f, vs, truncation);
  std::vector<Coord> missing;
  std::set_difference(brute.begin(), brute.end(), fast.begin(), fast.end(),
                      std::back_inserter(missing));
  CHECK(missing.empty());
  // The brute force is pass 1's rule: integrating over the band updates exactly its leaves.
  CHECK(integrated_leaves(f, vs, truncation, band) == brute);
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    const BandLeaves serial = find_band(f, grids, IntegrationOptions{});
    CHECK(serial.origins == fast);
    CHECK(serial.boxes == band.boxes);
  }
  CHECK(band_leaf_origins(f, grids, IntegrationOptions{}) == fast);
  return {fast.size(), brute.size()};
}

Eigen::Matrix4d random_pose(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> pos(-2.5, 2.5);
  const Eigen::Quaterniond q = Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(pos(rng), pos(rng), pos(rng));
  return T;
}

// A depth image of a sloped plane with occluding rectangles (depth edges), speckle, holes, a few
// NaN and negative pixels, and depths down to 2 cm.
DepthFrame random_frame(std::mt19937& rng) {
  std::uniform_real_distribution<double> uni(0, 1);
  auto in = [&](double a, double b) { return a + (b - a) * uni(rng); };
  DepthFrame f;
  const int w = static_cast<int>(in(24, 96)), h = static_cast<int>(in(16, 72));
  f.k.width = w, f.k.height = h;
  f.k.fx = in(0.8, 1.6) * w, f.k.fy = f.k.fx * in(0.9, 1.1);
  f.k.cx = in(0.3, 0.7) * w, f.k.cy = in(0.3, 0.7) * h;
  f.depth = cv::Mat(h, w, CV_32F);
  const double a = in(0.2, 2.5), gu = in(-1.5, 1.5), gv = in(-1.5, 1.5);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u)
      f.depth.at<float>(v, u) =
          static_cast<float>(std::clamp(a + gu * u / w + gv * v / h, 0.02, 3.0));
  const int boxes = static_cast<int>(in(0, 5));
  for (int b = 0; b < boxes; ++b) {
    const int u0 = static_cast<int>(in(0, w)), v0 = static_cast<int>(in(0, h));
    const int u1 = std::min(w, u0 + static_cast<int>(in(1, w / 2.0))),
              v1 = std::min(h, v0 + static_cast<int>(in(1, h / 2.0)));
    const double d = in(0.02, 3.0), s = in(-0.5, 0.5);
    const bool hole = uni(rng) < 0.3;
    for (int v = v0; v < v1; ++v)
      for (int u = u0; u < u1; ++u)
        f.depth.at<float>(v, u) =
            hole ? 0.0f : static_cast<float>(std::clamp(d + s * (u - u0) / w, 0.02, 3.0));
  }
  const double holes = uni(rng) < 0.5 ? 0.0 : in(0.05, 0.6), speckle = in(0, 0.05);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      float& d = f.depth.at<float>(v, u);
      if (uni(rng) < speckle) d = static_cast<float>(in(0.02, 3.0));
      if (uni(rng) < holes) d = 0;
      if (uni(rng) < 0.002) d = uni(rng) < 0.5 ? std::numeric_limits<float>::quiet_NaN() : -1.0f;
    }
  f.camera_to_world = uni(rng) < 0.15 ? Eigen::Matrix4d::Identity() : random_pose(rng);
  return f;
}

}  // namespace

TEST_CASE("band on random depth images holds every leaf pass 1 updates", "[band]") {
  std::mt19937 rng(12);
  std::size_t fast = 0, brute = 0, worst_extra = 0;
  for (int i = 0; i < 60; ++i) {
    const DepthFrame f = random_frame(rng);
    const double vs = std::uniform_real_distribution<double>(0.04, 0.08)(rng);
    const double truncation = vs * std::uniform_real_distribution<double>(1.0, 5.0)(rng);
    INFO("frame " << i << ": " << f.depth.cols << "x" << f.depth.rows << ", voxel " << vs
                  << ", truncation " << truncation);
    const Comparison c = compare_band(f, vs, truncation);
    CHECK(c.brute > 0);
    fast += c.fast, brute += c.brute;
    worst_extra = std::max(worst_extra, c.fast - c.brute);
  }
  // Tight as well: only leaves within the rounding margins of the band come on top (measured: 2
  // of 3269 leaves, one per frame at most).
  INFO("band " << fast << " leaves, brute force " << brute << ", worst frame +" << worst_extra);
  CHECK(fast <= brute + brute / 200);
  CHECK(worst_extra <= 2);
}

TEST_CASE("band of an empty or one-pixel depth image", "[band]") {
  DepthFrame f;
  f.k.width = 32, f.k.height = 24, f.k.fx = f.k.fy = 30, f.k.cx = 15.5, f.k.cy = 11.5;
  f.depth = cv::Mat::zeros(24, 32, CV_32F);
  const MapGrids grids = empty_map(0.05, 0.15);
  CHECK(band_leaf_origins(f, grids, IntegrationOptions{}).empty());
  f.depth.at<float>(7, 20) = 1.3f;
  f.camera_to_world.topRightCorner<3, 1>() = Eigen::Vector3d(-0.3, 0.2, 0.1);
  const Comparison c = compare_band(f, 0.05, 0.15);
  // One pixel at 1.3 m covers 2 x 2 mm: its band is a 0.3 m segment of voxel centres along the
  // ray, in one to three leaves of 0.4 m.
  CHECK(c.brute >= 1);
  CHECK(c.brute <= 3);
  CHECK(c.fast <= c.brute + 2);
}

TEST_CASE("band on real 7-Scenes frames holds every leaf pass 1 updates", "[band][data]") {
  const std::filesystem::path dir = std::filesystem::path(PVDB_SHARED_DATA) / "7scenes-1000";
  if (!std::filesystem::exists(dir)) {
    WARN("skipped: " << dir << " is absent");
    return;
  }
  const Sequence seq = Sequence::open(dir);
  std::size_t fast = 0, brute = 0;
  for (std::size_t i : {std::size_t{0}, std::size_t{420}, std::size_t{999}}) {
    const FrameData data = seq.load(i, false);
    DepthFrame f;
    f.k = seq.depth_intrinsics();
    f.camera_to_world = data.pose.camera_to_world;
    f.depth = data.depth.clone();
    f.depth.setTo(0, (f.depth < 0.1) | (f.depth > 4.0));  // reconstruct's --depth-max 4
    INFO("frame " << i);
    const Comparison c = compare_band(f, 0.02, 0.08);
    CHECK(c.brute > 300);
    fast += c.fast, brute += c.brute;
  }
  INFO("band " << fast << " leaves, brute force " << brute);
  CHECK(fast <= brute + brute / 200);  // measured: the same 1857 leaves
}

TEST_CASE("a band scratch kept across frames of other sizes gives each frame's own band",
          "[band]") {
  std::mt19937 rng(21);
  BandScratch scratch;
  for (int i = 0; i < 40; ++i) {
    DepthFrame f = random_frame(rng);
    if (i % 3 == 0) {  // some frames large enough for the pyramid's parallel levels
      cv::resize(f.depth, f.depth, cv::Size(), 4, 4, cv::INTER_NEAREST);
      f.k.fx *= 4, f.k.fy *= 4, f.k.cx = (f.k.cx + 0.5) * 4 - 0.5,
                                f.k.cy = (f.k.cy + 0.5) * 4 - 0.5;
      f.k.width = f.depth.cols, f.k.height = f.depth.rows;
    }
    INFO("frame " << i << ": " << f.depth.cols << "x" << f.depth.rows);
    const MapGrids grids = empty_map(0.05, 0.15);
    const BandLeaves fresh = find_band(f, grids, IntegrationOptions{});
    const BandLeaves kept = find_band(f, grids, IntegrationOptions{}, &scratch);
    CHECK(kept.origins == fresh.origins);
    CHECK(kept.boxes == fresh.boxes);
  }
}
