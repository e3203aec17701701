// Point-cloud sequence readers: KITTI odometry / SemanticKITTI (velodyne .bin, calib.txt Tr,
// poses.txt in camera-0 frame, .label files) and the generic points/N.ply + pose/N.txt layout,
// on hand-made fixtures with known answers, plus the real KITTI scan of the shared data.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <limits>

#include "fixtures.h"
#include "input_error.h"
#include "io/point_sequence.h"
#include "io/semantic_kitti.h"
#include "kitti_fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

// Tr: velodyne -> camera 0, a 90 degree turn about z plus (1, 2, 3).
const std::string kCalib = std::string(kKittiProjections) + "Tr: 0 -1 0 1 1 0 0 2 0 0 1 3\n";

// Camera-0 poses: a shift of 10 along camera x; a 90 degree turn about camera x.
const char* const kPoses =
    "1 0 0 10 0 1 0 0 0 0 1 0\n"
    "1 0 0 0 0 0 -1 0 0 1 0 0\n";

std::uint32_t label(std::uint32_t semantic, std::uint32_t instance) {
  return semantic | (instance << 16);
}

fs::path kitti_fixture(const std::string& name, const std::string& calib = kCalib) {
  const fs::path dir = fresh_dir(name);
  write_text(dir / "calib.txt", calib);
  write_text(dir / "poses.txt", kPoses);
  write_text(dir / "velodyne" / "000000.bin",
             bin_of({{3, 0, 0, 0.5f}, {10, 5, -1, 0.1f}, {0.5f, 0, 0, 0}, {100, 0, 0, 0}}));
  write_text(dir / "velodyne" / "000001.bin", bin_of({{4, 4, 4, 0}}));
  return dir;
}

}  // namespace

TEST_CASE("KITTI: scans, the Tr^-1 * pose * Tr sensor poses and the range filter") {
  const fs::path dir = kitti_fixture("kitti_basic");
  const PointSequence seq = PointSequence::open(dir);
  REQUIRE(seq.layout() == PointLayout::kKitti);
  REQUIRE(seq.size() == 2);
  CHECK(seq.min_range() == 2.0);
  CHECK(seq.max_range() == 70.0);
  CHECK_FALSE(seq.has_labels());
  // Hand-computed: Tr^-1 * [I | (10,0,0)] * Tr = [I | R^T (10,0,0)] with R the z turn.
  Eigen::Matrix4d expected0 = Eigen::Matrix4d::Identity();
  expected0.topRightCorner<3, 1>() = Eigen::Vector3d(0, -10, 0);
  // Tr^-1 * [Rx | 0] * Tr = [R^T Rx R | R^T (Rx t - t)], worked out by hand.
  Eigen::Matrix4d expected1;
  expected1 << 0, 0, -1, -5, 0, 1, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1;
  const PointFrameData f0 = seq.load(0, false);
  const PointFrameData f1 = seq.load(1, false);
  CHECK(f0.pose.status == PoseStatus::kValid);
  CHECK((f0.pose.camera_to_world - expected0).cwiseAbs().maxCoeff() < 1e-12);
  CHECK((f1.pose.camera_to_world - expected1).cwiseAbs().maxCoeff() < 1e-12);
  CHECK(seq.pose_source(1) == (dir / "poses.txt").string() + " line 2");
  // 0.5 m is nearer than 2 m, 100 m farther than 70 m.
  REQUIRE(f0.points.size() == 2);
  CHECK(f0.points[0] == Eigen::Vector3f(3, 0, 0));
  CHECK(f0.points[1] == Eigen::Vector3f(10, 5, -1));
  CHECK(f0.out_of_range == 2);
  CHECK(f0.non_finite == 0);
  // Options: another range, and Tr_velo_to_cam as KITTI raw names it.
  PointSequenceOptions wide;
  wide.min_range = 0;
  wide.max_range = 0;  // unlimited
  CHECK(PointSequence::open(dir, wide).load(0, false).points.size() == 4);
  std::string raw_calib = kCalib;
  raw_calib.replace(raw_calib.find("Tr:"), 3, "Tr_velo_to_cam:");
  const fs::path raw = kitti_fixture("kitti_raw_calib", raw_calib);
  CHECK((PointSequence::open(raw).load(1, false).pose.camera_to_world - expected1)
            .cwiseAbs()
            .maxCoeff() < 1e-12);
}

TEST_CASE("KITTI: --poses overrides poses.txt; NaN poses are reported, not thrown") {
  const fs::path dir = kitti_fixture("kitti_poses_file");
  write_text(dir / "other.txt", "1 0 0 0 0 1 0 0 0 0 1 0\nnan 0 0 0 0 1 0 0 0 0 1 0\n");
  PointSequenceOptions options;
  options.poses_file = (dir / "other.txt").string();
  const PointSequence seq = PointSequence::open(dir, options);
  CHECK(seq.load(0, false).pose.camera_to_world.isApprox(Eigen::Matrix4d::Identity()));
  CHECK(seq.load(1, false).pose.status == PoseStatus::kNonFinite);
  CHECK(seq.pose_source(1) == (dir / "other.txt").string() + " line 2");
}

TEST_CASE("KITTI: non-finite points are dropped and counted") {
  const fs::path dir = kitti_fixture("kitti_nan");
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  write_text(dir / "velodyne" / "000000.bin",
             bin_of({{nan, 1, 1, 0}, {5, 0, 0, 0}, {5, inf, 0, 0}, {0, 0, nan, 0}, {0, 6, 0, 0}}));
  const PointFrameData f = PointSequence::open(dir).load(0, false);
  CHECK(f.non_finite == 3);
  REQUIRE(f.points.size() == 2);
  CHECK(f.points[1] == Eigen::Vector3f(0, 6, 0));
}

TEST_CASE("KITTI: bad scan sizes, short label files and bad calibration are one-line errors") {
  const fs::path dir = kitti_fixture("kitti_bad");
  write_text(dir / "velodyne" / "000001.bin", std::string(20, '\0'));
  const PointSequence seq = PointSequence::open(dir);
  CHECK(error_of([&] { seq.load(1, false); }) ==
        (dir / "velodyne" / "000001.bin").string() +
            ": size of 20 bytes is not a multiple of 16 (float32 x y z reflectance per point)");
  write_text(dir / "velodyne" / "000001.bin", bin_of({{4, 4, 4, 0}}));
  write_text(dir / "labels" / "000000.label", labels_of({label(10, 1), label(40, 0), label(0, 0)}));
  const PointSequence labelled = PointSequence::open(dir);
  CHECK(error_of([&] { labelled.load(0, true); }) ==
        (dir / "labels" / "000000.label").string() + ": holds 3 labels for the 4 points of " +
            (dir / "velodyne" / "000000.bin").string());
  CHECK(error_of([&] {
          labelled.load(1, true);
        }).find("000001.label: cannot open SemanticKITTI label file") != std::string::npos);

  const fs::path no_tr = kitti_fixture("kitti_no_tr", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  CHECK(error_of([&] { PointSequence::open(no_tr); }) ==
        (no_tr / "calib.txt").string() +
            ": no 'Tr:' or 'Tr_velo_to_cam:' line (velodyne-to-camera transform)");
  const fs::path short_tr = kitti_fixture("kitti_short_tr", "Tr: 1 0 0 0 0 1 0 0 0 0 1\n");
  CHECK(error_of([&] { PointSequence::open(short_tr); }) ==
        (short_tr / "calib.txt").string() + ": line 1: Tr needs 12 numbers (3x4), found 11");
  const fs::path few = kitti_fixture("kitti_few_poses");
  write_text(few / "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n");
  CHECK(error_of([&] { PointSequence::open(few); }) ==
        (few / "poses.txt").string() + ": holds 1 poses, but " +
            (few / "velodyne" / "000001.bin").string() + " needs pose 1");
  write_text(few / "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 x 0 0 0 1 0\n");
  CHECK(error_of([&] { PointSequence::open(few); }) ==
        (few / "poses.txt").string() + ": line 2: not a number: 'x'");
}

TEST_CASE("KITTI: labels decode to SemanticKITTI train classes and per-scan segments") {
  const fs::path dir = kitti_fixture("kitti_labels");
  write_text(dir / "velodyne" / "000000.bin",
             bin_of({{5, 0, 0, 0},
                     {5, 1, 0, 0},
                     {6, 0, 0, 0},
                     {7, 0, 0, 0},
                     {8, 0, 0, 0},
                     {9, 0, 0, 0},
                     {0.1f, 0, 0, 0},  // out of range: its label is skipped with it
                     {10, 0, 0, 0},
                     {11, 0, 0, 0},
                     {12, 0, 0, 0}}));
  write_text(dir / "labels" / "000000.label",
             labels_of({label(10, 7),      // car, instance 7
                        label(252, 7),     // moving-car, instance 7: the same car
                        label(10, 8),      // another car
                        label(40, 3),      // road (stuff: the instance id is ignored)
                        label(60, 0),      // lane-marking -> road
                        label(0, 0),       // unlabeled
                        label(30, 2),      // (out of range)
                        label(30, 0),      // person without an instance id -> void
                        label(300, 1),     // not in the table -> void
                        label(254, 9)}));  // moving-person -> person
  const PointSequence seq = PointSequence::open(dir);
  REQUIRE(seq.has_labels());
  const PointFrameData f = seq.load(0, true);
  REQUIRE(f.points.size() == 9);
  const PointSegmentation& s = f.segmentation;
  REQUIRE(s.segment_of_point.size() == 9);
  // Segments in (category, instance) order: car 7, car 8, person 9, road.
  REQUIRE(s.segments.size() == 4);
  CHECK(s.segments[0].category_id == 1);
  CHECK(s.segments[0].is_thing);
  CHECK(s.segments[2].category_id == 6);
  CHECK(s.segments[3].category_id == 9);
  CHECK_FALSE(s.segments[3].is_thing);
  CHECK(s.segment_of_point == std::vector<std::int32_t>{0, 0, 1, 3, 3, -1, -1, -1, 2});
  REQUIRE(s.warnings.size() == 2);
  CHECK(s.warnings[0].find("1 points of thing categories without an instance id") !=
        std::string::npos);
  CHECK(s.warnings[1].find(
            "1 points with semantic ids outside the SemanticKITTI table (first: 300)") !=
        std::string::npos);
}

TEST_CASE("SemanticKITTI class table: 19 train classes, 8 things, moving classes folded") {
  const CategorySet c = semantic_kitti_categories();
  REQUIRE(c.all().size() == 19);
  CHECK(c.find(1)->name == "car");
  CHECK(c.find(8)->name == "motorcyclist");
  CHECK(c.find(8)->is_thing);
  CHECK(c.find(9)->name == "road");
  CHECK_FALSE(c.find(9)->is_thing);
  CHECK(c.find(19)->name == "traffic-sign");
  CHECK(semantic_kitti_train_id(258) == 4);  // moving-truck -> truck
  CHECK(semantic_kitti_train_id(253) == 7);  // moving-bicyclist -> bicyclist
  CHECK(semantic_kitti_train_id(13) == 5);   // bus -> other-vehicle
  CHECK(semantic_kitti_train_id(52) == 0);   // other-structure -> unlabeled
  CHECK(semantic_kitti_train_id(81) == 19);
  CHECK(semantic_kitti_train_id(12) == -1);
  CHECK(semantic_kitti_train_id(70000) == -1);
}

TEST_CASE("Point clouds: ASCII and binary PLY scans, 4x4 poses, labels, instances, scores") {
  const fs::path dir = fresh_dir("points_layout");
  write_text(dir / "panoptic_categories.json",
             R"({"categories": [{"id": 3, "name": "box", "isthing": 1},
                                {"id": 5, "name": "floor", "isthing": 0}]})");
  write_text(dir / "points" / "0.ply",
             "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
             "property float z\nproperty int label\nproperty int instance\nproperty float score\n"
             "end_header\n1 2 3 3 4 0.5\n-1 0 0 3 4 1\nnan 0 0 5 0 1\n0 0 -2 5 0 0.25\n");
  // Binary: doubles, no score.
  std::string binary =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\n"
      "property double y\nproperty double z\nproperty uchar label\nproperty int instance\n"
      "end_header\n";
  auto put_point = [&](double x, double y, double z, std::uint8_t l, std::int32_t i) {
    for (double v : {x, y, z}) binary.append(reinterpret_cast<const char*>(&v), 8);
    binary.append(reinterpret_cast<const char*>(&l), 1);
    binary.append(reinterpret_cast<const char*>(&i), 4);
  };
  put_point(0.25, 0.5, 4, 3, 1);
  put_point(7, 0, 0, 5, 0);
  write_text(dir / "points" / "1.ply", binary);
  write_text(dir / "pose" / "0.txt", "1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n");
  write_text(dir / "pose" / "1.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");

  REQUIRE(PointSequence::detect(dir));
  const PointSequence seq = PointSequence::open(dir);
  REQUIRE(seq.layout() == PointLayout::kPointCloud);
  REQUIRE(seq.size() == 2);
  CHECK(seq.has_labels());
  CHECK(seq.min_range() == 0);
  CHECK(seq.max_range() == 0);
  CHECK(seq.categories().find(3)->name == "box");

  const PointFrameData a = seq.load(0, true);
  CHECK(a.pose.camera_to_world.topRightCorner<3, 1>() == Eigen::Vector3d(1, 2, 3));
  CHECK(a.non_finite == 1);
  REQUIRE(a.points.size() == 3);
  CHECK(a.points[2] == Eigen::Vector3f(0, 0, -2));
  REQUIRE(a.segmentation.segments.size() == 2);
  CHECK(a.segmentation.segment_of_point == std::vector<std::int32_t>{0, 0, 1});
  CHECK(a.segmentation.segments[0].score == Approx(0.75));
  CHECK(a.segmentation.segments[1].score == Approx(0.25));
  CHECK(a.segmentation.segments[1].category_id == 5);

  const PointFrameData b = seq.load(1, true);
  REQUIRE(b.points.size() == 2);
  CHECK(b.points[0] == Eigen::Vector3f(0.25f, 0.5f, 4));
  CHECK(b.segmentation.segment_of_point == std::vector<std::int32_t>{0, 1});
  CHECK(b.segmentation.segments[0].score == 1.0f);
  CHECK(seq.load(1, false).segmentation.segments.empty());

  // A range limit; a missing pose file; a fractional label.
  PointSequenceOptions near;
  near.max_range = 5;
  const PointFrameData c = PointSequence::open(dir, near).load(1, false);
  CHECK(c.points.size() == 1);
  CHECK(c.out_of_range == 1);
  fs::remove(dir / "pose" / "1.txt");
  CHECK(error_of([&] { seq.load(1, false); }).find("pose/1.txt: cannot open file") !=
        std::string::npos);
  write_text(dir / "points" / "0.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nproperty float label\nend_header\n1 2 3 2.5\n");
  CHECK(error_of([&] { seq.load(0, true); }) ==
        (dir / "points" / "0.ply").string() + ": vertex 0 has label 2.5, not a 32-bit integer");
  CHECK(error_of([&] {
          PointSequence::open(fresh_dir("points_none"));
        }).find("unknown point-cloud layout") != std::string::npos);
}

TEST_CASE("Real KITTI scan: 19,463 points, velodyne frame (x forward, z up, ground 1.73 m below)") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "kitti-scan-000003";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir.string() << " is absent (shared data not available)");
    return;
  }
  const PointSequence seq = PointSequence::open(dir);
  REQUIRE(seq.size() == 1);
  const PointFrameData f = seq.load(0, false);
  CHECK(f.points.size() + f.out_of_range + f.non_finite == 19463);
  CHECK(f.non_finite == 0);
  CHECK(f.points.size() > 18000);
  // The identity camera pose gives the identity sensor pose (Tr^-1 * I * Tr).
  CHECK(f.pose.camera_to_world.isApprox(Eigen::Matrix4d::Identity(), 1e-9));
  // The scan is cropped to the front camera's view: x > 0; the road lies at z near -1.73.
  std::vector<float> ground;
  std::size_t forward = 0;
  for (const auto& p : f.points) {
    if (p.x() > 0) ++forward;
    if (p.x() > 5 && p.x() < 10 && std::abs(p.y()) < 2) ground.push_back(p.z());
  }
  CHECK(forward > 0.99 * f.points.size());
  REQUIRE(ground.size() > 100);
  std::nth_element(ground.begin(), ground.begin() + ground.size() / 4, ground.end());
  const float low_quartile = ground[ground.size() / 4];
  CHECK(low_quartile == Approx(-1.73).margin(0.15));
}
