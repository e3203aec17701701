// A rig of range sensors (io/point_rig.h) on hand-made KITTI and point-cloud fixtures: the merge
// order by times.txt and scan by scan, the poses in the first sensor's world (Tr_0^-1 pose Tr_s,
// worked out by hand), the numbering, and one-line errors for rigs that cannot be merged.
#include <catch2/catch.hpp>

#include "fixtures.h"
#include "input_error.h"
#include "io/point_rig.h"
#include "kitti_fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

// Sensor 0 to camera 0: a 90 degree turn about z plus (1, 2, 3).
const char* const kTr0 = "Tr: 0 -1 0 1 1 0 0 2 0 0 1 3\n";
// Sensor 1 = sensor 0 * E, E a 90 degree turn about z plus (0.5, 0, 0): Tr0 * E by hand.
const char* const kTr1 = "Tr: -1 0 0 1 0 -1 0 2.5 0 0 1 3\n";
// Camera-0 poses: a shift of 10 along camera x; then the identity.
const char* const kPoses = "1 0 0 10 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 0\n";

// A KITTI sensor with two scans of one point each (x = 10 + 10 * sensor + scan) and `times`.
fs::path kitti_sensor(const fs::path& dir, int sensor, const char* tr, const std::string& times) {
  write_text(dir / "calib.txt", std::string(kKittiProjections) + tr);
  write_text(dir / "poses.txt", kPoses);
  if (!times.empty()) write_text(dir / "times.txt", times);
  for (int n = 0; n < 2; ++n)
    write_text(dir / "velodyne" / ("00000" + std::to_string(n) + ".bin"),
               bin_of({{10.0f + 10 * sensor + n, 0, 0, 0}}));
  return dir;
}

Eigen::Matrix4d matrix(std::initializer_list<double> rows) {
  Eigen::Matrix4d m;
  auto it = rows.begin();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = *it++;
  return m;
}

// Which sensor's scan each position of the rig holds, as "s:x" with x the scan's first point.
std::vector<std::string> order_of(const PointRig& rig) {
  std::vector<std::string> order;
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const PointFrameData f = rig.load(i, false);
    order.push_back(std::to_string(rig.sensor_of(i)) + ":" +
                    std::to_string(static_cast<int>(f.points.at(0).x())));
  }
  return order;
}

}  // namespace

TEST_CASE("rig: KITTI sensors merge by times.txt, posed by Tr_0^-1 * pose * Tr_s") {
  const fs::path root = fresh_dir("rig_kitti");
  const fs::path a = kitti_sensor(root / "a", 0, kTr0, "0.0\n0.1\n");
  const fs::path b = kitti_sensor(root / "b", 1, kTr1, "0.05\n0.15\n");
  const PointRig rig = PointRig::open({a, b});
  REQUIRE(rig.size() == 4);
  CHECK(rig.sensors() == 2);
  CHECK(rig.timed());
  CHECK(order_of(rig) == std::vector<std::string>{"0:10", "1:20", "0:11", "1:21"});
  for (std::size_t i = 0; i < 4; ++i) CHECK(rig.frame_number(i) == static_cast<int>(i));
  CHECK(rig.index_in_sensor(3) == 1);
  // Sensor 0 alone: Tr^-1 [I | (10, 0, 0)] Tr = [I | (0, -10, 0)] (as the sequence test).
  const Eigen::Matrix4d s0 = matrix({1, 0, 0, 0, 0, 1, 0, -10, 0, 0, 1, 0, 0, 0, 0, 1});
  CHECK((rig.load(0, false).pose.camera_to_world - s0).cwiseAbs().maxCoeff() < 1e-12);
  // Sensor 1: Tr0^-1 P Tr1 = Tr0^-1 P Tr0 E = [I | (0, -10, 0)] [Rz90 | (0.5, 0, 0)].
  const Eigen::Matrix4d s1 = matrix({0, -1, 0, 0.5, 1, 0, 0, -10, 0, 0, 1, 0, 0, 0, 0, 1});
  const PointFrameData f1 = rig.load(1, false);
  CHECK((f1.pose.camera_to_world - s1).cwiseAbs().maxCoeff() < 1e-12);
  CHECK(f1.number == 1);
  CHECK((rig.sensor_world_to_rig(1) - matrix({0, -1, 0, 0.5, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}))
            .cwiseAbs()
            .maxCoeff() < 1e-12);
  // The second scan of sensor 1 (pose I): Tr0^-1 Tr1 = E.
  CHECK(
      (rig.load(3, false).pose.camera_to_world - rig.sensor_world_to_rig(1)).cwiseAbs().maxCoeff() <
      1e-12);
  CHECK(rig.pose_source(3) == (b / "poses.txt").string() + " line 2");

  // Equal times keep sensor order; without times.txt in every sensor, scan by scan.
  const fs::path c = kitti_sensor(root / "c", 1, kTr1, "0.0\n0.1\n");
  CHECK(order_of(PointRig::open({c, a})) ==
        std::vector<std::string>{"0:20", "1:10", "0:21", "1:11"});
  const fs::path d = kitti_sensor(root / "d", 1, kTr1, "");
  const PointRig untimed = PointRig::open({a, d});
  CHECK_FALSE(untimed.timed());
  CHECK(order_of(untimed) == std::vector<std::string>{"0:10", "1:20", "0:11", "1:21"});
  // One sensor is the sequence itself, numbered by its own scan numbers.
  const PointRig one = PointRig::open({b});
  REQUIRE(one.size() == 2);
  CHECK(one.load(1, false).pose.camera_to_world ==
        PointSequence::open(b).load(1, false).pose.camera_to_world);
  CHECK(one.frame_number(1) == 1);
}

TEST_CASE("rig: point-cloud sensors keep their own sensor-to-world poses") {
  const fs::path root = fresh_dir("rig_points");
  for (int s = 0; s < 2; ++s) {
    const fs::path dir = root / std::to_string(s);
    for (int n = 0; n < 2; ++n) {
      write_text(dir / "points" / (std::to_string(n) + ".ply"),
                 "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                 "y\nproperty float z\nend_header\n" +
                     std::to_string(10 + 100 * s + n) + " 0 0\n");
      write_text(
          dir / "pose" / (std::to_string(n) + ".txt"),
          "1 0 0 " + std::to_string(s) + "\n0 1 0 " + std::to_string(n) + "\n0 0 1 0\n0 0 0 1\n");
    }
  }
  const PointRig rig = PointRig::open({root / "0", root / "1"});
  CHECK(order_of(rig) == std::vector<std::string>{"0:10", "1:110", "0:11", "1:111"});
  const PointFrameData f = rig.load(3, false);
  CHECK(f.pose.camera_to_world(0, 3) == 1.0);
  CHECK(f.pose.camera_to_world(1, 3) == 1.0);
  CHECK(rig.pose_source(3) == (root / "1" / "pose" / "1.txt").string());
}

TEST_CASE("rig: sensors that cannot be merged are one-line errors") {
  const fs::path root = fresh_dir("rig_errors");
  const fs::path a = kitti_sensor(root / "a", 0, kTr0, "0.0\n0.1\n");
  CHECK(error_of([&] {
          PointRig::open({a, root / "a" / "."});
        }) == (root / "a" / ".").string() + ": appears twice in the rig (each sensor once)");
  const fs::path short_times = kitti_sensor(root / "short", 1, kTr1, "0.0\n");
  CHECK(error_of([&] {
          PointRig::open({a, short_times});
        }) == (short_times / "times.txt").string() + ": holds 1 times, but " +
                  (short_times / "velodyne" / "000001.bin").string() + " needs time 1");
  const fs::path backwards = kitti_sensor(root / "back", 1, kTr1, "0.2\n0.1\n");
  CHECK(error_of([&] {
          PointRig::open({a, backwards});
        }) ==
        (backwards / "times.txt").string() + ": line 2: runs backwards (0.100000 after 0.200000)");
  const fs::path word = kitti_sensor(root / "word", 1, kTr1, "0.0\nsoon\n");
  CHECK(error_of([&] {
          PointRig::open({a, word});
        }) == (word / "times.txt").string() + ": line 2: not a time: 'soon'");
  const fs::path labelled = kitti_sensor(root / "labelled", 1, kTr1, "0.0\n0.1\n");
  write_text(labelled / "labels" / "000000.label", std::string(4, '\0'));
  CHECK(error_of([&] {
          PointRig::open({a, labelled});
        }) == labelled.string() + ": has per-point labels; the rig's first sensor has none");
  const fs::path images = root / "images";
  write_text(images / "color" / "0.jpg", "x");
  CHECK(error_of([&] {
          PointRig::open({a, images});
        }) ==
        images.string() +
            ": not a point-cloud layout (KITTI velodyne/ or points/ + pose/): a rig's sensors "
            "are range sensors");
  const fs::path cloud = root / "cloud";
  write_text(cloud / "points" / "0.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
             "y\nproperty float z\nend_header\n1 0 0\n");
  write_text(cloud / "pose" / "0.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  CHECK(error_of([&] {
          PointRig::open({a, cloud});
        }) == cloud.string() + ": is a points sequence; the rig's first sensor is kitti");
}
