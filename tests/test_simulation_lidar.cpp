// The LiDAR simulator: analytic ray hits on a box face, a yawed box corner, a cylinder and the
// ground; the HDL-64E beam table; a written sequence read back by io/point_sequence gives the
// simulated sensor poses and the labels; byte-identical output for 1 and 2 threads; bad options.
#include <tbb/global_control.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "io/error.h"
#include "io/ply.h"
#include "io/point_rig.h"
#include "io/point_sequence.h"
#include "simulation/lidar.h"
#include "simulation/point_segmentation_errors.h"
#include "simulation/simulate_lidar.h"
#include "simulation/street_scene.h"

using namespace pvdb;
using namespace pvdb::sim;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("pvdb_test_lidar_" + name);
  fs::remove_all(p);
  return p;
}

std::map<std::string, std::string> read_tree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file() || e.is_symlink()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    files[fs::relative(e.path(), root).string()] = s.str();
  }
  return files;
}

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// A road along x, a box ahead, a yawed box to the left, a pole behind.
StreetScene hand_scene() {
  StreetScene s;
  s.objects = {{kitti::kRoad, 0},
               {kitti::kTerrain, 0},
               {kitti::kBuilding, 0},
               {kitti::kCar, 1},
               {kitti::kPole, 0}};
  StreetPrimitive wall;  // x in [10, 12], y in [-1, 1], z in [0, 3]
  wall.cx = 11, wall.cy = 0, wall.hx = 1, wall.hy = 1, wall.z0 = 0, wall.z1 = 3, wall.object = 2;
  StreetPrimitive car = wall;  // a 2 x 2 m box at (0, 20) turned by 45 degrees: corner first
  car.cx = 0, car.cy = 20, car.yaw = 45 * kDeg, car.object = 3;
  StreetPrimitive pole;
  pole.kind = StreetPrimitive::kCylinder;
  pole.cx = -15, pole.cy = 0, pole.radius = 0.5, pole.z0 = 0, pole.z1 = 3.0, pole.object = 4;
  s.primitives = {wall, car, pole};
  s.roads.push_back({Eigen::Vector2d(-100, -5), Eigen::Vector2d(100, 5)});
  s.bounds.setEmpty();
  for (const auto& p : s.primitives) s.bounds.extend(p.footprint());
  for (const auto& r : s.roads) s.bounds.extend(r);
  return s;
}

Eigen::Vector3d dir(double elevation_deg, double azimuth_deg) {
  const double el = elevation_deg * kDeg, az = azimuth_deg * kDeg;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

LidarSimulationOptions small_street(const fs::path& out) {
  LidarSimulationOptions o;
  o.out = out;
  o.seed = 7;
  o.scans = 6;
  o.azimuth_steps = 180;
  o.segmentation_errors = 0.5;
  return o;
}

// Points of the route, every `step` metres, that lie on no road.
int off_road_points(const StreetScene& scene, double step) {
  int off = 0;
  for (double s = 0; s < scene.route_length(); s += step) {
    Eigen::Vector2d p;
    double heading;
    scene.route_at(s, p, heading);
    bool on_road = false;
    for (const auto& r : scene.roads) on_road = on_road || r.contains(p);
    off += !on_road;
  }
  return off;
}

}  // namespace

TEST_CASE(
    "lidar: rays hit box faces, a yawed corner, a cylinder and the ground at the analytic range") {
  const StreetScene scene = hand_scene();
  const StreetRaycaster caster(scene, 4.0);
  const Eigen::Vector3d origin(0, 0, 1.73);
  // Level beam forward: the wall's face x = 10.
  RayHit h = caster.cast(origin, dir(0, 0), 120);
  CHECK(h.object == 2);
  CHECK(h.range == Approx(10.0).margin(1e-12));
  // 5 degrees down: still the wall (the ground would be 1.73 / tan 5 = 19.8 m away), at
  // 10 / cos 5 degrees, 0.855 m above the road.
  h = caster.cast(origin, dir(-5, 0), 120);
  CHECK(h.object == 2);
  CHECK(h.range == Approx(10.0 / std::cos(5 * kDeg)).margin(1e-12));
  // 10 degrees down: the road first, at 1.73 / sin 10 degrees (9.81 m ahead).
  h = caster.cast(origin, dir(-10, 0), 120);
  CHECK(h.object == kGroundRoad);
  CHECK(h.range == Approx(1.73 / std::sin(10 * kDeg)).margin(1e-12));
  // Sideways and down, past the road's edge at y = 5: terrain.
  h = caster.cast(origin, dir(-15, 90), 120);
  CHECK(h.object == kGroundTerrain);
  CHECK(h.range == Approx(1.73 / std::sin(15 * kDeg)).margin(1e-12));
  // Left: the yawed box shows its corner at y = 20 - sqrt(2).
  h = caster.cast(origin, dir(0, 90), 120);
  CHECK(h.object == 3);
  CHECK(h.range == Approx(20.0 - std::sqrt(2.0)).margin(1e-12));
  // Behind: the pole's side at x = -14.5, and its top cap seen from above.
  h = caster.cast(origin, dir(0, 180), 120);
  CHECK(h.object == 4);
  CHECK(h.range == Approx(14.5).margin(1e-12));
  const Eigen::Vector3d above(-15.2, 0, 5.0);
  h = caster.cast(above, Eigen::Vector3d(0, 0, -1), 120);
  CHECK(h.object == 4);
  CHECK(h.range == Approx(2.0).margin(1e-12));
  // Up into the sky: nothing within range; a range limit shorter than the wall: nothing.
  CHECK(caster.cast(origin, dir(30, 0), 120).object == -1);
  CHECK(caster.cast(origin, dir(0, 0), 9.5).object == -1);
}

TEST_CASE("lidar: the HDL-64E table and a noise-free scan put returns where the rays hit") {
  const LidarModel m = LidarModel::hdl64e();
  REQUIRE(m.elevations.size() == 64);
  CHECK(m.elevations.front() == Approx(2.0));
  CHECK(m.elevations[31] == Approx(-8.33));
  CHECK(m.elevations[32] == Approx(-8.83));
  CHECK(m.elevations.back() == Approx(-24.8));
  CHECK(m.max_range == 120.0);
  CHECK(m.mount_height == Approx(1.73));

  const StreetScene scene = hand_scene();
  const StreetRaycaster caster(scene);
  LidarModel exact = m;
  exact.azimuth_steps = 4;  // 0, 90, 180, 270 degrees
  exact.range_noise = 0, exact.dropout = -1;
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose(2, 3) = 1.73;
  const std::vector<LidarPoint> points = lidar_scan(caster, scene, exact, pose, 1, 0);
  // Beam 0 (+2 degrees) forward hits the wall at 10 / cos 2 degrees: the first point.
  REQUIRE(!points.empty());
  CHECK(points[0].object == 2);
  CHECK(points[0].sensor.x() == Approx(10.0).margin(1e-5));
  CHECK(points[0].sensor.z() == Approx(10.0 * std::tan(2 * kDeg)).margin(1e-5));
  CHECK(points[0].exact.z() == Approx(1.73 + 10.0 * std::tan(2 * kDeg)).margin(1e-9));

  // With noise: ranges scatter by about 2 cm around the truth.
  LidarModel noisy = m;
  noisy.azimuth_steps = 360;
  noisy.dropout = -1;
  const std::vector<LidarPoint> scan = lidar_scan(caster, scene, noisy, pose, 1, 0);
  double sum = 0, sum2 = 0;
  for (const LidarPoint& p : scan) {
    const double e =
        p.sensor.cast<double>().norm() - (p.exact - pose.topRightCorner<3, 1>()).norm();
    sum += e, sum2 += e * e;
  }
  const double n = static_cast<double>(scan.size());
  CHECK(std::abs(sum / n) < 0.002);
  CHECK(std::sqrt(sum2 / n) == Approx(0.02).epsilon(0.05));
}

TEST_CASE("lidar: the street and town routes, sizes and classes") {
  const StreetScene street = generate_street(0, StreetSize::kStreet);
  CHECK(street.route_length() == Approx(190.0));
  const StreetScene town = generate_street(0, StreetSize::kTown);
  CHECK(town.route_length() > 1200.0);  // at least 1 km of driving, with six turns
  int turns = 0;
  for (const RoutePiece& p : town.route) turns += p.curvature != 0;
  CHECK(turns == 6);
  std::set<int> classes;
  int things = 0;
  for (const StreetObject& o : town.objects) {
    classes.insert(o.semantic);
    things += o.instance > 0;
    if (o.instance > 0) CHECK(kitti::is_thing(o.semantic));
  }
  for (int c :
       {kitti::kCar, kitti::kTruck, kitti::kBicycle, kitti::kPerson, kitti::kRoad, kitti::kSidewalk,
        kitti::kBuilding, kitti::kFence, kitti::kVegetation, kitti::kTerrain, kitti::kPole})
    CHECK(classes.count(c) == 1);
  CHECK(things > 200);
  // The route stays on the road, clear of every primitive (the car drives through nothing).
  CHECK(off_road_points(town, 5) == 0);
  for (double s = 0; s < town.route_length(); s += 5) {
    Eigen::Vector2d p;
    double heading;
    town.route_at(s, p, heading);
    for (const StreetPrimitive& prim : town.primitives) {
      if (!prim.footprint().contains(p)) continue;
      CHECK(prim.z0 > 2.0);  // only overhanging tree crowns may be above the car
    }
  }
  // A larger town (--blocks): (N + 1) rows of 90 N m joined by N legs of 90 m, 2 N turns of
  // 8 m radius (each 16 - 4 pi m shorter than its corner), the route on the road throughout.
  for (int blocks : {1, 6}) {
    const StreetScene big = generate_street(0, StreetSize::kTown, blocks);
    const double corner = 16 - 4 * std::acos(-1.0);
    CHECK(big.route_length() ==
          Approx((blocks + 1) * 90.0 * blocks + blocks * 90.0 - 2 * blocks * corner));
    int big_turns = 0;
    for (const RoutePiece& p : big.route) big_turns += p.curvature != 0;
    CHECK(big_turns == 2 * blocks);
    CHECK(off_road_points(big, 10) == 0);
  }
  CHECK(generate_street(0, StreetSize::kTown, 6).route_length() > 4000);
  CHECK(generate_street(0, StreetSize::kTown, 3).primitives.size() == town.primitives.size());
  CHECK_THROWS_WITH(generate_street(0, StreetSize::kTown, 21), "--blocks: must be within 1..20");
  CHECK_THROWS_WITH(parse_street_size("village"),
                    "--size: unknown LiDAR scene size 'village' (expected street or town)");
}

TEST_CASE("lidar: a written sequence reads back with the simulated sensor poses and labels") {
  const fs::path out = scratch("readback");
  const LidarSimulationOptions o = small_street(out);
  const LidarSimulationSummary s = simulate_lidar(o);
  CHECK(s.scans == 6);
  CHECK(s.driven == Approx(5.0));
  const StreetScene scene = generate_street(o.seed, o.size);
  const LidarModel model = LidarModel::hdl64e();
  const Eigen::Matrix4d first_inv = lidar_sensor_pose(scene, o, model, 0).inverse();

  const PointSequence seq = PointSequence::open(out);
  REQUIRE(seq.size() == 6);
  REQUIRE(seq.has_labels());
  CHECK((seq.velodyne_to_camera() - kitti_velodyne_to_camera()).cwiseAbs().maxCoeff() < 1e-15);
  std::ifstream poses(out / "poses.txt");
  std::string line0;
  std::getline(poses, line0);
  CHECK(line0.rfind("1.000000000000e+00 0.000000000000e+00", 0) == 0);  // pose 0 = I (KITTI)
  for (std::size_t n = 0; n < seq.size(); ++n) {
    const PointFrameData f = seq.load(n, true);
    const Eigen::Matrix4d expected =
        first_inv * lidar_sensor_pose(scene, o, model, static_cast<int>(n));
    CHECK((f.pose.camera_to_world - expected).cwiseAbs().maxCoeff() < 1e-9);
    CHECK(f.pose.status == PoseStatus::kValid);
    CHECK(f.segmentation.warnings.empty());
    CHECK(f.segmentation.segments.size() > 5);
  }
  // The car moves 1 m along +x (the first sensor's forward axis) per scan, 1.73 m above the road.
  CHECK(seq.load(5, false).pose.camera_to_world(0, 3) == Approx(5.0).margin(1e-9));

  // Labels: semantic | instance << 16, instances on things only, one id per object throughout.
  std::map<std::uint32_t, std::set<std::uint32_t>> classes_of_instance;
  std::ifstream raw(out / "labels" / "000000.label", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(raw)), {});
  for (std::size_t i = 0; i + 4 <= bytes.size(); i += 4) {
    std::uint32_t v;
    std::memcpy(&v, bytes.data() + i, 4);
    const std::uint32_t sem = v & 0xFFFFu, inst = v >> 16;
    CHECK((inst > 0) == kitti::is_thing(static_cast<int>(sem)));
    if (inst > 0) classes_of_instance[inst].insert(sem);
  }
  CHECK(!classes_of_instance.empty());
  for (const auto& [inst, classes] : classes_of_instance) CHECK(classes.size() == 1);

  // The predicted sequence opens as a sequence of its own, on the same scans and poses.
  const PointSequence predicted = PointSequence::open(out / "predicted");
  REQUIRE(predicted.size() == 6);
  const PointFrameData p3 = predicted.load(3, true), g3 = seq.load(3, true);
  CHECK(p3.points.size() == g3.points.size());
  CHECK(p3.pose.camera_to_world == g3.pose.camera_to_world);

  // The GT points: in the first scan's sensor frame, road at z = -1.73, labels of train ids.
  const Mesh gt = read_ply(out / "gt_points.ply");
  CHECK(gt.vertices.size() == s.gt_points);
  REQUIRE(gt.labels.size() == gt.vertices.size());
  std::size_t road = 0;
  for (std::size_t i = 0; i < gt.vertices.size(); ++i) {
    if (gt.labels[i] != 9) continue;  // road
    ++road;
    CHECK(gt.vertices[i].z() == Approx(-1.73).margin(1e-5));
    CHECK(gt.instances[i] == 0);
  }
  CHECK(road > 1000);
}

TEST_CASE("lidar: a second sensor's scans land in the first sensor's world through the rig") {
  // R = Rz Ry Rx: a yaw of 90 degrees takes x to y; a pitch of 90 takes x to -z.
  CHECK(
      (extrinsics_from(0, 0, 0, 0, 0, 90).topLeftCorner<3, 1>() - Eigen::Vector3d::UnitY()).norm() <
      1e-15);
  CHECK(
      (extrinsics_from(0, 0, 0, 0, 90, 0).topLeftCorner<3, 1>() + Eigen::Vector3d::UnitZ()).norm() <
      1e-15);
  const fs::path out = scratch("rig");
  LidarSimulationOptions o = small_street(out);
  o.noise = false;
  o.second_sensor = true;
  // Low on the front bumper, turned to look back and tilted 10 degrees down (pitch > 0 turns
  // the forward axis down about y).
  o.second_to_first = extrinsics_from(1.2, 0.3, -1.0, 0, 10, 180);
  const LidarSimulationSummary s = simulate_lidar(o);
  const StreetScene scene = generate_street(o.seed, o.size);
  const LidarModel model = LidarModel::hdl64e();
  const Eigen::Matrix4d first_inv = lidar_sensor_pose(scene, o, model, 0).inverse();

  const PointRig rig = PointRig::open({out, out / "sensor1"});
  REQUIRE(rig.size() == 12);
  CHECK(rig.timed());
  CHECK((rig.sensor_world_to_rig(1) - o.second_to_first).cwiseAbs().maxCoeff() < 1e-9);
  std::size_t road = 0;
  for (std::size_t i = 0; i < rig.size(); ++i) {
    CHECK(rig.sensor_of(i) == i % 2);  // one time a scan for both sensors: sensor order
    const PointFrameData f = rig.load(i, true);
    const int n = static_cast<int>(i / 2);
    const Eigen::Matrix4d expected = first_inv * lidar_sensor_pose(scene, o, model, n) *
                                     (i % 2 ? o.second_to_first : Eigen::Matrix4d::Identity());
    CHECK((f.pose.camera_to_world - expected).cwiseAbs().maxCoeff() < 1e-9);
    if (i % 2 == 0) continue;
    // Exact ranges: the second sensor's road returns, posed by the rig, lie on the road plane,
    // 1.73 m below the first sensor (the kerbs are 0.15 m higher).
    for (std::size_t k = 0; k < f.points.size(); ++k) {
      const std::int32_t seg = f.segmentation.segment_of_point[k];
      if (seg < 0 || f.segmentation.segments[seg].category_id != 9) continue;  // road
      const Eigen::Vector3d w =
          (f.pose.camera_to_world * f.points[k].cast<double>().homogeneous()).head<3>();
      CHECK(w.z() == Approx(-1.73).margin(1e-5));
      ++road;
    }
  }
  CHECK(road > 1000);
  // The GT holds both sensors' hits: more than the first sensor's alone.
  LidarSimulationOptions single = small_street(scratch("rig_single"));
  single.noise = false;
  CHECK(s.gt_points > simulate_lidar(single).gt_points);
  CHECK(fs::read_symlink(out / "sensor1" / "poses.txt") == "../poses.txt");
  // The predicted labels' sequences merge by the same times.
  CHECK(PointRig::open({out / "predicted", out / "sensor1" / "predicted"}).timed());

  o.second_to_first(0, 0) = 2;
  CHECK_THROWS_WITH(simulate_lidar(o),
                    "--second-sensor: extrinsics must be a finite rigid transform");
}

TEST_CASE("lidar: the same seed gives the same bytes with 1 and 2 threads") {
  const fs::path one = scratch("threads1"), two = scratch("threads2");
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    simulate_lidar(small_street(one));
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    simulate_lidar(small_street(two));
  }
  const auto a = read_tree(one), b = read_tree(two);
  CHECK(a.size() == 6 * 3 + 4);  // bin, label, predicted label per scan; calib, poses, times, gt
  CHECK(a == b);
  // Another seed gives another street.
  LidarSimulationOptions other = small_street(scratch("seed8"));
  other.seed = 8;
  simulate_lidar(other);
  CHECK(read_tree(other.out).at("velodyne/000000.bin") != a.at("velodyne/000000.bin"));
}

TEST_CASE("lidar: predicted labels at strength 0 are the exact ones under per-scan ids") {
  std::vector<Eigen::Vector3f> pts;
  std::vector<int> sem, obj;
  for (int i = 0; i < 300; ++i) {
    pts.emplace_back(static_cast<float>(i % 10) * 0.1f, 0.0f, static_cast<float>(i / 10) * 0.05f);
    const bool car = i < 200;
    sem.push_back(car ? kitti::kCar : kitti::kRoad);
    obj.push_back(car ? (i < 100 ? 3 : 9) : 0);
  }
  Rng rng(5);
  const std::vector<std::uint32_t> out = predict_point_labels(pts, sem, obj, 0.0, rng);
  std::set<std::uint32_t> ids_a, ids_b;
  for (int i = 0; i < 300; ++i) {
    CHECK((out[i] & 0xFFFFu) == static_cast<std::uint32_t>(sem[i]));
    if (i < 100)
      ids_a.insert(out[i] >> 16);
    else if (i < 200)
      ids_b.insert(out[i] >> 16);
    else
      CHECK((out[i] >> 16) == 0);
  }
  REQUIRE(ids_a.size() == 1);
  REQUIRE(ids_b.size() == 1);
  CHECK(*ids_a.begin() != *ids_b.begin());
  CHECK(*ids_a.begin() != 0);
  // Strong errors change something: misses, swaps, splits or merges.
  Rng rng2(5);
  const std::vector<std::uint32_t> bad = predict_point_labels(pts, sem, obj, 3.0, rng2);
  std::set<std::uint32_t> segments;
  for (int i = 0; i < 200; ++i) segments.insert(bad[i]);
  CHECK(segments != std::set<std::uint32_t>{out[0], out[100]});
}

TEST_CASE("lidar: bad options are one-line errors naming the option") {
  LidarSimulationOptions o = small_street(scratch("bad"));
  o.scans = 500;
  CHECK_THROWS_AS(simulate_lidar(o), InputError);
  try {
    simulate_lidar(o);
  } catch (const InputError& e) {
    CHECK(std::string(e.what()).rfind("--scans: 500 scans need", 0) == 0);
  }
  o.scans = 2;
  o.azimuth_steps = 3;
  CHECK_THROWS_WITH(simulate_lidar(o), "--azimuth-steps: must be within 16..20000");
  o.azimuth_steps = 100;
  o.segmentation_errors = -1;
  CHECK_THROWS_WITH(simulate_lidar(o), "--seg-errors: strength must be within 0..10");
}
