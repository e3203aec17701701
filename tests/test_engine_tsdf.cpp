// TSDF integration, marching cubes and .vdb files on analytic scenes with exact depth.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <tbb/global_control.h>

#include "engine/mapper.h"
#include "grids/map_file.h"
#include "io/error.h"
#include "map_compare.h"
#include "synthetic.h"

using namespace pvdb;
using pvdb::testing::Primitive;

namespace {

FrameInput frame_of(const std::vector<Primitive>& scene, const Intrinsics& k, const Eigen::Matrix4d& pose,
                    int number = 0) {
  const auto r = pvdb::testing::render(scene, k, pose);
  FrameInput in;
  in.frame_number = number;
  in.depth = r.depth;
  in.intrinsics = k;
  in.camera_to_world = pose;
  return in;
}

std::vector<Eigen::Matrix4d> orbit(const Eigen::Vector3d& centre, double radius, int n) {
  std::vector<Eigen::Matrix4d> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n, h = (i % 3 - 1) * 0.5 * radius;
    poses.push_back(pvdb::testing::look_at(centre + Eigen::Vector3d(radius * std::cos(a), radius * std::sin(a), h), centre));
  }
  poses.push_back(pvdb::testing::look_at(centre + Eigen::Vector3d(0.01, 0, radius), centre));
  poses.push_back(pvdb::testing::look_at(centre + Eigen::Vector3d(0.01, 0, -radius), centre));
  return poses;
}

std::filesystem::path temp_dir(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() / ("pvdb_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  return p;
}

}  // namespace

TEST_CASE("fronto-parallel plane: zero crossing within 0.1 voxel", "[tsdf]") {
  for (double vs : {0.02, 0.05}) {
    MapperOptions o;
    o.voxel_size = vs;
    o.with_color = false;
    Mapper mapper(o);
    const double plane_z = 1.2345;
    const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, plane_z}, {0, 0, -1}, 1}};
    const auto k = pvdb::testing::test_camera();
    mapper.integrate(frame_of(scene, k, Eigen::Matrix4d::Identity()));
    for (double x : {-0.2, 0.0, 0.1}) {
      // Walk the voxel column through the band and interpolate the zero crossing.
      double crossing = -1;
      for (int i = static_cast<int>((plane_z - 0.2) / vs); i < (plane_z + 0.2) / vs; ++i) {
        const auto a = mapper.sample({x, 0, i * vs}), b = mapper.sample({x, 0, (i + 1) * vs});
        if (a.observed && b.observed && a.tsdf > 0 && b.tsdf <= 0) crossing = (i + a.tsdf / (a.tsdf - b.tsdf)) * vs;
      }
      REQUIRE(crossing > 0);
      CHECK(std::abs(crossing - plane_z) < 0.1 * vs);
    }
    const Mesh mesh = mapper.mesh();
    REQUIRE(mesh.faces.size() > 100);
    for (const auto& v : mesh.vertices) REQUIRE(std::abs(v.z() - plane_z) < 0.1 * vs);
  }
}

TEST_CASE("sphere mesh: RMS distance to the true sphere under 0.2 voxel", "[tsdf][mesh]") {
  const Eigen::Vector3d centre(0.3, -0.2, 1.0);
  const double radius = 0.4;
  const std::vector<Primitive> scene{{Primitive::kSphere, centre, {radius, 0, 0}, 1}};
  const auto k = pvdb::testing::test_camera(200, 150);
  for (double vs : {0.02, 0.05}) {
    MapperOptions o;
    o.voxel_size = vs;
    o.with_color = false;
    Mapper mapper(o);
    for (const auto& pose : orbit(centre, 1.3, 36)) mapper.integrate(frame_of(scene, k, pose));
    const Mesh mesh = mapper.mesh();
    REQUIRE(mesh.vertices.size() > 200);
    double sq = 0;
    for (const auto& v : mesh.vertices) {
      const double e = (v.cast<double>() - centre).norm() - radius;
      sq += e * e;
    }
    const double rms = std::sqrt(sq / mesh.vertices.size());
    INFO("voxel " << vs << " rms " << rms);
    CHECK(rms < 0.2 * vs);
    // Closed, clean surface: every edge is shared by exactly two faces, no vertex repeats.
    std::map<std::pair<int, int>, int> edge_uses;
    for (const auto& f : mesh.faces)
      for (int e = 0; e < 3; ++e) {
        const int a = f[e], b = f[(e + 1) % 3];
        ++edge_uses[{std::min(a, b), std::max(a, b)}];
      }
    for (const auto& [edge, uses] : edge_uses) REQUIRE(uses == 2);
    std::set<std::tuple<float, float, float>> unique;
    for (const auto& v : mesh.vertices) unique.insert({v.x(), v.y(), v.z()});
    CHECK(unique.size() == mesh.vertices.size());
    // Faces are oriented outwards: normals point away from the centre.
    int outward = 0;
    for (const auto& f : mesh.faces) {
      const Eigen::Vector3f a = mesh.vertices[f[0]], b = mesh.vertices[f[1]], c = mesh.vertices[f[2]];
      const Eigen::Vector3f n = (b - a).cross(c - a);
      outward += n.dot((a + b + c) / 3 - centre.cast<float>()) > 0;
    }
    CHECK(outward == static_cast<int>(mesh.faces.size()));
  }
}

TEST_CASE("no faces where nothing was observed", "[tsdf][mesh]") {
  // A corner of a room with a box on the floor, seen from one side only.
  const std::vector<Primitive> scene{
      {Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},         // floor z = 0
      {Primitive::kPlane, {0, 2.0, 0}, {0, -1, 0}, 2},      // wall y = 2
      {Primitive::kBox, {-0.3, 0.8, 0}, {0.3, 1.2, 0.5}, 3}};
  MapperOptions o;
  o.voxel_size = 0.04;
  o.with_color = false;
  Mapper mapper(o);
  const auto k = pvdb::testing::test_camera(200, 150);
  for (double x : {-0.4, 0.0, 0.4})
    mapper.integrate(frame_of(scene, k, pvdb::testing::look_at({x, -0.8, 1.4}, {0, 1.0, 0.2})));
  const Mesh mesh = mapper.mesh();
  REQUIRE(mesh.faces.size() > 500);
  auto surface_distance = [&](const Eigen::Vector3d& p) {
    double d = std::min(std::abs(p.z()), std::abs(p.y() - 2.0));
    const Eigen::Vector3d lo(-0.3, 0.8, 0), hi(0.3, 1.2, 0.5);
    const Eigen::Vector3d q = p.cwiseMax(lo).cwiseMin(hi);
    double box = (p - q).norm();
    if (box == 0) box = std::min({p.x() - lo.x(), hi.x() - p.x(), p.y() - lo.y(), hi.y() - p.y(), hi.z() - p.z()});
    return std::min(d, box);
  };
  double worst = 0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, surface_distance(v.cast<double>()));
  // A face at the edge of observed space or behind a surface would sit up to a truncation away.
  CHECK(worst < 0.75 * o.voxel_size);
}

TEST_CASE("same map whatever the thread count, and .vdb round trip voxel for voxel", "[tsdf][vdb]") {
  const Eigen::Vector3d centre(0, 0, 1.5);
  const std::vector<Primitive> scene{{Primitive::kSphere, centre, {0.5, 0, 0}, 1},
                                     {Primitive::kPlane, {0, 0, 0.8}, {0, 0, 1}, 2}};
  const auto k = pvdb::testing::test_camera(160, 120);
  const auto dir = temp_dir("determinism");
  std::vector<MapFile> maps;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapperOptions o;
    o.voxel_size = 0.03;
    Mapper mapper(o);
    for (const auto& pose : orbit(centre, 1.6, 8)) {
      FrameInput in = frame_of(scene, k, pose);
      in.color = cv::Mat(k.height, k.width, CV_8UC3, cv::Scalar(10, 200, 30));
      mapper.integrate(in);
    }
    const auto path = dir / ("map" + std::to_string(threads) + ".vdb");
    mapper.save(path);
    maps.push_back(load_map(path));
    // The counts kept frame by frame equal counts over the whole saved map.
    CHECK(mapper.observed_voxel_count() == maps.back().grids.weight->activeVoxelCount());
    CHECK(mapper.leaf_count() == maps.back().grids.tsdf->tree().leafCount());
    // The loaded map meshes exactly as the live one.
    const Mesh live = mapper.mesh(), loaded = Mapper::load(path).mesh();
    REQUIRE(live.vertices.size() == loaded.vertices.size());
    REQUIRE(live.faces == loaded.faces);
  }
  pvdb::testing::require_same_grids(maps[0].grids, maps[1].grids);
  CHECK(maps[0].grids.settings.voxel_size == Approx(0.03));
  CHECK(maps[0].grids.settings.truncation == Approx(0.09));
  std::filesystem::remove_all(dir);
}

TEST_CASE("loading a .vdb that lacks a grid names the grid", "[vdb]") {
  openvdb::initialize();
  const auto dir = temp_dir("foreign");
  const auto path = dir / "foreign.vdb";
  auto tsdf = openvdb::FloatGrid::create(0.1f);
  tsdf->setName("tsdf");
  openvdb::MetaMap meta;
  meta.insertMeta("format_version", openvdb::Int32Metadata(1));
  meta.insertMeta("voxel_size", openvdb::DoubleMetadata(0.05));
  meta.insertMeta("truncation", openvdb::DoubleMetadata(0.15));
  openvdb::io::File(path.string()).write({tsdf}, meta);
  REQUIRE_THROWS_WITH(load_map(path), Catch::Contains("lacks the 'weight' grid") && Catch::Contains("foreign.vdb"));
  openvdb::io::File(path.string()).write({tsdf});
  REQUIRE_THROWS_WITH(load_map(path), Catch::Contains("lacks the 'format_version' metadata"));
  std::ofstream(path) << "not a vdb";
  REQUIRE_THROWS_WITH(load_map(path), Catch::Contains("not a readable .vdb file"));
  REQUIRE_THROWS_WITH(load_map(dir / "missing.vdb"), Catch::Contains("missing.vdb: map file is missing"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("weight cap and running average", "[tsdf]") {
  MapperOptions o;
  o.voxel_size = 0.05;
  o.max_weight = 3;
  o.with_color = false;
  Mapper mapper(o);
  const auto k = pvdb::testing::test_camera();
  // Four observations of a plane at 1.0 m then one at 1.1 m: the voxel at 1.0 m sees sdf 0 four
  // times (weight capped at 3), then sdf 0.1: (0 * 3 + 0.1) / 4 = 0.025.
  for (int i = 0; i < 4; ++i)
    mapper.integrate(frame_of({{Primitive::kPlane, {0, 0, 1.0}, {0, 0, -1}, 1}}, k, Eigen::Matrix4d::Identity()));
  auto s = mapper.sample({0, 0, 1.0});
  CHECK(s.weight == 3);
  CHECK(s.tsdf == Approx(0).margin(1e-6));
  mapper.integrate(frame_of({{Primitive::kPlane, {0, 0, 1.1}, {0, 0, -1}, 1}}, k, Eigen::Matrix4d::Identity()));
  s = mapper.sample({0, 0, 1.0});
  CHECK(s.weight == 3);
  CHECK(s.tsdf == Approx(0.025).margin(1e-6));
}

TEST_CASE("non-finite pose and mismatched images are rejected", "[tsdf]") {
  Mapper mapper(MapperOptions{});
  const auto k = pvdb::testing::test_camera();
  FrameInput in = frame_of({{Primitive::kPlane, {0, 0, 1.0}, {0, 0, -1}, 1}}, k, Eigen::Matrix4d::Identity());
  in.camera_to_world(0, 3) = std::numeric_limits<double>::infinity();
  REQUIRE_THROWS_WITH(mapper.integrate(in), Catch::Contains("pose is not finite"));
  in.camera_to_world = Eigen::Matrix4d::Identity();
  in.intrinsics.width += 1;
  REQUIRE_THROWS_WITH(mapper.integrate(in), Catch::Contains("does not match"));
}
