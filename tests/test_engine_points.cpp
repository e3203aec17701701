// The point-set front end (ray-based TSDF for LiDAR-like scans) through the Mapper: surfaces of an
// analytic scan, thread-count independence, per-point labels feeding association and votes, and
// the real KITTI scan against vdbfusion's figure.
#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <unordered_map>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include "engine/mapper.h"
#include "fixtures.h"
#include "grids/map_file.h"
#include "io/point_sequence.h"
#include "io/semantic_kitti.h"
#include "map_compare.h"
#include "point_scenes.h"

using namespace pvdb;
using pvdb::testing::Box;
using pvdb::testing::Scan;
using pvdb::testing::scan_scene;
namespace fs = std::filesystem;

namespace {

// The scan as the sensor sees it: points in a sensor frame turned by `yaw` about z.
PointFrameInput input_of(const Scan& scan, const Eigen::Vector3d& origin, double yaw, int number) {
  PointFrameInput in;
  in.frame_number = number;
  Eigen::Matrix3d R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  in.sensor_to_world.topLeftCorner<3, 3>() = R;
  in.sensor_to_world.topRightCorner<3, 1>() = origin;
  for (const auto& p : scan.world)
    in.points.push_back((R.transpose() * (p - origin)).cast<float>());
  return in;
}

PointSegmentation segmentation_of(const Scan& scan, const CategorySet& categories) {
  std::vector<std::int32_t> category(scan.category.begin(), scan.category.end());
  std::vector<std::int32_t> instance(scan.instance.begin(), scan.instance.end());
  return segment_points(category, instance, {}, categories, "test");
}

// Distance from p to the surface of the box (inside or outside).
double distance_to_box_surface(const Eigen::Vector3d& p, const Box& b) {
  const bool inside = (p.array() >= b.lo.array()).all() && (p.array() <= b.hi.array()).all();
  if (!inside) return (p - p.cwiseMax(b.lo).cwiseMin(b.hi)).norm();
  return std::min((p - b.lo).minCoeff(), (b.hi - p).minCoeff());
}

const Box kRoom{{-4.0, -3.2, -1.5}, {4.3, 3.0, 2.1}, 9, 0};

}  // namespace

namespace {

// How far a mesh of kRoom lies from its planes: the mean over all vertices, and the worst over
// the vertices away from the room's edges (where two planes meet, only one plane is near).
struct PlaneErrors {
  double mean = 0, worst_flat = 0;
  std::size_t flat = 0;
};

PlaneErrors room_plane_errors(const Mesh& mesh) {
  PlaneErrors e;
  double sum = 0;
  for (const auto& v : mesh.vertices) {
    const Eigen::Vector3d p = v.cast<double>();
    const double d = distance_to_box_surface(p, kRoom);
    sum += d;
    const Eigen::Vector3d lo = p - kRoom.lo, hi = kRoom.hi - p;
    std::array<double, 6> to_plane{lo.x(), lo.y(), lo.z(), hi.x(), hi.y(), hi.z()};
    std::sort(to_plane.begin(), to_plane.end());
    if (std::abs(to_plane[1]) > 0.5) {
      e.worst_flat = std::max(e.worst_flat, d);
      ++e.flat;
    }
  }
  e.mean = sum / mesh.vertices.size();
  return e;
}

// vdbfusion's KITTI settings (10 cm voxels, 0.3 m truncation), no colour; the room scan's origin.
MapperOptions kitti_options() {
  MapperOptions o;
  o.voxel_size = 0.1;
  o.truncation = 0.3;
  o.with_color = false;
  return o;
}
const Eigen::Vector3d kRoomScanOrigin(0.13, -0.07, 0.21);

}  // namespace

TEST_CASE("analytic scan: the room's planes are meshed within 0.2 voxel", "[points][tsdf]") {
  const Eigen::Vector3d origin = kRoomScanOrigin;
  const Scan scan = scan_scene(kRoom, {}, origin, 0.5, 89.5);
  const MapperOptions o = kitti_options();
  Mapper mapper(o);
  const FrameStats stats = mapper.integrate(input_of(scan, origin, 0.7, 0));
  CHECK(stats.valid_pixels == scan.world.size());
  CHECK(stats.band_leaves > 0);
  const Mesh mesh = mapper.mesh();
  REQUIRE(mesh.vertices.size() > 10000);
  const PlaneErrors e = room_plane_errors(mesh);
  INFO("mean " << e.mean << " m, worst away from edges " << e.worst_flat << " m over " << e.flat
               << " vertices");
  CHECK(e.mean < 0.2 * o.voxel_size);
  CHECK(e.flat > mesh.vertices.size() / 2);
  CHECK(e.worst_flat < 0.2 * o.voxel_size);
  // Every wall is there: vertices near each of the six planes.
  for (int a = 0; a < 3; ++a)
    for (double bound : {kRoom.lo[a], kRoom.hi[a]}) {
      const auto near =
          std::count_if(mesh.vertices.begin(), mesh.vertices.end(),
                        [&](const Eigen::Vector3f& v) { return std::abs(v[a] - bound) < 0.05; });
      CHECK(near > 500);
    }
  // Points behind the sensor's origin or at it are skipped, a non-finite pose is refused.
  PointFrameInput bad = input_of(scan, origin, 0, 1);
  bad.points[0] = Eigen::Vector3f(NAN, 0, 0);
  bad.points[1] = Eigen::Vector3f::Zero();
  CHECK(mapper.integrate(bad).valid_pixels == scan.world.size() - 2);
  bad.sensor_to_world(0, 3) = NAN;
  CHECK_THROWS_AS(mapper.integrate(bad), std::invalid_argument);
}

TEST_CASE("merged integration: one ray per voxel, the room's planes within 0.4 voxel",
          "[points][tsdf][merge]") {
  // The same scan as above, its points merged per voxel: a third of the rays. A merged ray's
  // sdf is exact along its own direction only, so a voxel beside it takes the error of its
  // offset (up to half a voxel times the tangent of the incidence): measured 0.026 voxel mean,
  // 0.32 worst away from the edges, against 0.026 and under 0.2 for a ray per point; the merged
  // rays reach 2.4 % fewer voxels at the surface's rims, so the mesh has that many fewer vertices.
  const Eigen::Vector3d origin = kRoomScanOrigin;
  const Scan scan = scan_scene(kRoom, {}, origin, 0.5, 89.5);
  MapperOptions o = kitti_options();
  std::vector<Mesh> meshes;
  for (PointIntegrator integrator : {PointIntegrator::kSimple, PointIntegrator::kMerged}) {
    o.point_integrator = integrator;
    Mapper mapper(o);
    mapper.integrate(input_of(scan, origin, 0.7, 0));
    meshes.push_back(mapper.mesh());
  }
  const PlaneErrors e = room_plane_errors(meshes[1]);
  INFO("merged: mean " << e.mean << " m, worst away from edges " << e.worst_flat << " m; "
                       << meshes[1].vertices.size() << " vertices, " << meshes[0].vertices.size()
                       << " with a ray per point");
  CHECK(e.mean < 0.05 * o.voxel_size);
  CHECK(e.worst_flat < 0.4 * o.voxel_size);
  CHECK(std::abs(static_cast<double>(meshes[1].vertices.size()) / meshes[0].vertices.size() - 1) <
        0.05);
}

TEST_CASE("point weighting: constant 1, linear drop-off behind the surface", "[points][tsdf]") {
  // Checked through the map: one ray straight at a wall; voxels behind the wall get w < 1.
  const Eigen::Vector3d origin(0, 0, 0);
  Scan scan;
  scan.world.push_back({2.0, 0, 0});
  scan.category.push_back(0);
  scan.instance.push_back(0);
  for (PointWeighting w : {PointWeighting::kConstant, PointWeighting::kLinear}) {
    MapperOptions o;
    o.voxel_size = 0.1;
    o.truncation = 0.4;
    o.with_color = false;
    o.point_weighting = w;
    Mapper mapper(o);
    mapper.integrate(input_of(scan, origin, 0, 0));
    // In front: sdf = +0.2 at x = 1.8; behind: sdf = -0.3 at x = 2.3 (0.3 > one voxel).
    const auto front = mapper.sample({1.8, 0, 0}), back = mapper.sample({2.3, 0, 0});
    REQUIRE(front.observed);
    REQUIRE(back.observed);
    CHECK(front.tsdf == Approx(0.2).margin(1e-5));
    CHECK(back.tsdf == Approx(-0.3).margin(1e-5));
    CHECK(front.weight == 1.0f);
    // Linear: (0.4 - 0.3) / (0.4 - 0.1) = 1/3.
    CHECK(back.weight == Approx(w == PointWeighting::kConstant ? 1.0 : 1.0 / 3.0));
    CHECK_FALSE(mapper.sample({2.5, 0, 0}).observed);  // beyond the band
    CHECK_FALSE(mapper.sample({1.5, 0, 0}).observed);  // in front of it, without carving
  }
}

TEST_CASE("labelled points of two objects give two instances of the right classes",
          "[points][panoptic]") {
  const CategorySet categories = semantic_kitti_categories();
  // A car (1) and a person (6) on a road floor (9) in a room of buildings (13).
  Box room = kRoom;
  room.category = 13;
  const Box car{{1.5, -1.0, -1.5}, {3.0, 0.2, -0.2}, 1, 0};
  const Box person{{-2.4, 1.0, -1.5}, {-1.9, 1.5, 0.3}, 6, 0};
  std::vector<Box> objects{car, person};
  const MapperOptions o = kitti_options();
  Mapper mapper(o);
  const Eigen::Vector3d origins[3] = {{0.1, -0.1, 0.2}, {0.5, 0.6, 0.1}, {-0.4, -0.5, 0.3}};
  // Random per-scan instance ids, as a network's output has them.
  const int ids[3][2] = {{5, 9}, {2, 1}, {7, 3}};
  for (int f = 0; f < 3; ++f) {
    objects[0].instance = ids[f][0];
    objects[1].instance = ids[f][1];
    const Scan scan = scan_scene(room, objects, origins[f], 0.5, 60);
    // The floor is road, the rest of the room building.
    Scan labelled = scan;
    for (std::size_t i = 0; i < scan.world.size(); ++i)
      if (labelled.category[i] == 13 && scan.world[i].z() < room.lo.z() + 1e-6)
        labelled.category[i] = 9;
    const PointSegmentation seg = segmentation_of(labelled, categories);
    PointFrameInput in = input_of(scan, origins[f], 0.3 * f, f);
    in.segmentation = &seg;
    const FrameStats s = mapper.integrate(in);
    CHECK(s.detections == 2);
    CHECK(s.stuff_segments == 2);
    CHECK(s.new_instances == (f == 0 ? 2 : 0));
    CHECK(s.matches == (f == 0 ? 0 : 2));
  }
  const double theta = o.class_threshold;
  const auto car_voxel = mapper.sample({1.5, -0.4, -0.8});      // the car's -x face
  const auto person_voxel = mapper.sample({-1.9, 1.25, -0.5});  // the person's +x face
  const auto road_voxel = mapper.sample({0.0, 1.0, -1.5});
  const auto wall_voxel = mapper.sample({4.3, 0.0, 0.5});
  REQUIRE(car_voxel.observed);
  REQUIRE(person_voxel.observed);
  CHECK(car_voxel.instance != 0);
  CHECK(person_voxel.instance != 0);
  CHECK(car_voxel.instance != person_voxel.instance);
  CHECK(mapper.instances().class_of(car_voxel.instance, theta) == 1);
  CHECK(mapper.instances().class_of(person_voxel.instance, theta) == 6);
  CHECK(mapper.instances().class_of(road_voxel.instance, theta) == 9);
  CHECK(mapper.instances().class_of(wall_voxel.instance, theta) == 13);
  // Two thing instances and two stuff ids in the table: nothing else.
  const nlohmann::json table = mapper.instances_json();
  int things = 0, stuff = 0;
  for (const auto& r : table["instances"]) (r.at("thing").get<bool>() ? things : stuff)++;
  CHECK(things == 2);
  CHECK(stuff == 2);
  // The mesh carries the classes: car-labelled vertices lie on the car.
  const Mesh mesh = mapper.mesh(MeshColor::kSemantic);
  std::size_t car_vertices = 0, car_on_car = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (mesh.labels[i] != 1) continue;
    ++car_vertices;
    if (distance_to_box_surface(mesh.vertices[i].cast<double>(), car) < 0.1) ++car_on_car;
  }
  CHECK(car_vertices > 100);
  CHECK(car_on_car > 0.95 * car_vertices);
}

TEST_CASE("rays with a component under 1e-12 of either sign are walked as parallel to that axis",
          "[points][tsdf]") {
  // Points x = eps off the plane x = 0 through the sensor: each ray's x component is about
  // 2e-14 (inv = +inf whatever its sign), so it must give the map of the rays in that plane.
  const auto map_of = [](float eps) {
    MapperOptions o;
    o.voxel_size = 0.1;
    o.with_color = false;
    Mapper mapper(o);
    PointFrameInput in;
    in.sensor_to_world.topRightCorner<3, 1>() = Eigen::Vector3d(0.02, 0.03, 0.01);
    for (int i = -3; i <= 3; ++i) in.points.push_back(Eigen::Vector3f(eps, 0.1f * i, 5.0f));
    mapper.integrate(in);
    const auto dir = pvdb::testing::fresh_dir("points_parallel");
    mapper.save(dir / "map.vdb");
    return load_map(dir / "map.vdb");
  };
  const MapFile in_plane = map_of(0.0f);
  REQUIRE(in_plane.grids.weight->activeVoxelCount() >= 30);  // 7 rays, a 0.6 m band each
  for (float eps : {-1e-14f, 1e-14f}) {
    INFO("eps " << eps);
    const MapFile off = map_of(eps);
    CHECK(off.grids.weight->activeVoxelCount() == in_plane.grids.weight->activeVoxelCount());
    auto weights = off.grids.weight->getConstAccessor();
    auto tsdf = off.grids.tsdf->getConstAccessor();
    for (auto it = in_plane.grids.weight->cbeginValueOn(); it; ++it) {
      float w = 0;
      REQUIRE(weights.probeValue(it.getCoord(), w));
      CHECK(w == *it);
      CHECK(tsdf.getValue(it.getCoord()) ==
            Approx(in_plane.grids.tsdf->tree().getValue(it.getCoord())).margin(1e-5));
    }
  }
}

TEST_CASE("point frames: the same map and instances with 1 and 2 threads",
          "[points][determinism]") {
  const CategorySet categories = semantic_kitti_categories();
  const Box car{{1.5, -1.0, -1.5}, {3.0, 0.2, -0.2}, 1, 4};
  const auto dir = pvdb::testing::fresh_dir("points_determinism");
  for (int config : {0, 1, 2}) {  // a ray per point, with carving; merged points
    const bool carve = config == 1;
    std::vector<MapFile> maps;
    std::vector<std::string> tables;
    for (int threads : {1, 2}) {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      MapperOptions o;
      o.voxel_size = 0.08;
      o.with_color = false;
      o.carve = carve;
      o.point_weighting = carve ? PointWeighting::kLinear : PointWeighting::kConstant;
      if (config == 2) o.point_integrator = PointIntegrator::kMerged;
      Mapper mapper(o);
      for (int f = 0; f < 3; ++f) {
        const Eigen::Vector3d origin(0.2 * f, -0.1 * f, 0.15);
        const Scan scan = scan_scene(kRoom, {car}, origin, 0.7, 50);
        const PointSegmentation seg = segmentation_of(scan, categories);
        PointFrameInput in = input_of(scan, origin, 0.2 * f, f);
        in.segmentation = &seg;
        mapper.integrate(in);
      }
      const fs::path path =
          dir / ("map" + std::to_string(threads) + "_" + std::to_string(config) + ".vdb");
      mapper.save(path);
      maps.push_back(load_map(path));
      tables.push_back(mapper.instances_json().dump());
      // The counts kept frame by frame equal counts over the whole saved map.
      CHECK(mapper.observed_voxel_count() == maps.back().grids.weight->activeVoxelCount());
      CHECK(mapper.leaf_count() == maps.back().grids.tsdf->tree().leafCount());
    }
    INFO("config " << config);
    pvdb::testing::require_same_grids(maps[0].grids, maps[1].grids);
    CHECK(tables[0] == tables[1]);
    CHECK(maps[0].grids.tsdf->activeVoxelCount() > 10000);
  }
}

TEST_CASE("real KITTI scan: mesh within vdbfusion's distance of the points", "[points][kitti]") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "kitti-scan-000003";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir.string() << " is absent (shared data not available)");
    return;
  }
  const PointSequence seq = PointSequence::open(dir);  // KITTI range 2-70 m
  const PointFrameData f = seq.load(0, false);
  // vdbfusion's KITTI settings: 10 cm voxels, 0.3 m truncation, no carving, constant weight.
  Mapper mapper(kitti_options());
  PointFrameInput in;
  in.points = f.points;
  in.sensor_to_world = f.pose.camera_to_world;
  mapper.integrate(in);
  const Mesh mesh = mapper.mesh();
  REQUIRE(mesh.vertices.size() > 10000);
  // Nearest scan point of every vertex, through a hash grid of 0.5 m cells.
  const double cell = 0.5;
  auto key = [&](const Eigen::Vector3d& p) {
    const auto c = (p / cell).array().floor().cast<std::int64_t>();
    return (c.x() * 73856093) ^ (c.y() * 19349663) ^ (c.z() * 83492791);
  };
  std::unordered_map<std::int64_t, std::vector<Eigen::Vector3d>> grid;
  for (const auto& p : f.points) grid[key(p.cast<double>())].push_back(p.cast<double>());
  auto nearest = [&](const Eigen::Vector3d& v) {
    double best = std::numeric_limits<double>::infinity();
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(key(v + Eigen::Vector3d(dx, dy, dz) * cell));
          if (it == grid.end()) continue;
          for (const auto& p : it->second) best = std::min(best, (p - v).squaredNorm());
        }
    return std::sqrt(best);  // beyond one cell: capped below by the search, counted as 0.5+
  };
  double sum = 0;
  for (const auto& v : mesh.vertices) sum += std::min(nearest(v.cast<double>()), cell);
  const double mean = sum / mesh.vertices.size();
  // Coverage: points at 2-15 m with a vertex within 15 cm (vdbfusion: 86.8 %).
  std::unordered_map<std::int64_t, std::vector<Eigen::Vector3d>> vgrid;
  for (const auto& v : mesh.vertices) vgrid[key(v.cast<double>())].push_back(v.cast<double>());
  std::size_t near_points = 0, covered = 0;
  for (const auto& pf : f.points) {
    const Eigen::Vector3d p = pf.cast<double>();
    if (p.norm() > 15) continue;
    ++near_points;
    bool hit = false;
    for (int dx = -1; dx <= 1 && !hit; ++dx)
      for (int dy = -1; dy <= 1 && !hit; ++dy)
        for (int dz = -1; dz <= 1 && !hit; ++dz) {
          const auto it = vgrid.find(key(p + Eigen::Vector3d(dx, dy, dz) * cell));
          if (it == vgrid.end()) continue;
          for (const auto& v : it->second)
            if ((v - p).squaredNorm() < 0.15 * 0.15) {
              hit = true;
              break;
            }
        }
    covered += hit;
  }
  const double coverage = static_cast<double>(covered) / near_points;
  WARN("KITTI 000003 at 10 cm: " << mesh.vertices.size()
                                 << " vertices, mean vertex-to-nearest-point " << mean * 100
                                 << " cm (vdbfusion 6.2), " << coverage * 100
                                 << " % of points at 2-15 m within 15 cm (vdbfusion 86.8)");
  CHECK(mean < 0.07);
  CHECK(coverage > 0.85);
}
