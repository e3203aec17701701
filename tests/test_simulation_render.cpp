// The rasterizer against analytic ray casts: depth of a plane, a rotated box and a finely
// tessellated sphere; per-pixel object and class on a two-box scene; the mesh picture.
#include <catch2/catch.hpp>
#include <cmath>

#include "simulation/rasterizer.h"
#include "simulation/scene.h"

using namespace pvdb;
using namespace pvdb::sim;

namespace {

Camera test_camera(int w, int h, double f) {
  Camera c;
  c.intrinsics = {f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h};
  return c;
}

// Camera at `centre` looking along world +x with world +z up.
Eigen::Matrix4d looking_along_x(const Eigen::Vector3d& centre) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 1>(0, 0) = Eigen::Vector3d(0, -1, 0);
  m.block<3, 1>(0, 1) = Eigen::Vector3d(0, 0, -1);
  m.block<3, 1>(0, 2) = Eigen::Vector3d(1, 0, 0);
  m.block<3, 1>(0, 3) = centre;
  return m;
}

// World ray direction of pixel (u, v), scaled so that its camera-frame z is 1.
Eigen::Vector3d ray(const Camera& c, int u, int v) {
  const Intrinsics& k = c.intrinsics;
  return c.camera_to_world.block<3, 3>(0, 0) *
         Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
}

// Entry parameter of the ray o + t d into a box rotated by yaw about +Z around `pivot`
// (slab method in the box frame), or -1 when it misses.
double hit_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo,
               const Eigen::Vector3d& hi, double yaw, const Eigen::Vector3d& pivot) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d lo_o = r.transpose() * (o - pivot), ld = r.transpose() * d;
  double t0 = -1e18, t1 = 1e18;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(ld[a]) < 1e-15) {
      if (lo_o[a] < lo[a] || lo_o[a] > hi[a]) return -1;
      continue;
    }
    double ta = (lo[a] - lo_o[a]) / ld[a], tb = (hi[a] - lo_o[a]) / ld[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 && t0 > 0 ? t0 : -1;
}

}  // namespace

TEST_CASE("a fronto-parallel plane renders at its exact depth everywhere", "[render]") {
  Scene scene;
  SceneBuilder b(scene);
  b.begin_object(1, "wall", {200, 200, 200});
  b.add_quad({-5, -5, 2.0}, {10, 0, 0}, {0, 10, 0}, {200, 200, 200});
  Camera camera = test_camera(64, 48, 50);
  const RenderBuffers r = render_scene(scene, camera);
  int covered = 0;
  for (int v = 0; v < 48; ++v) {
    for (int u = 0; u < 64; ++u) {
      REQUIRE(r.face.at<int>(v, u) >= 0);
      REQUIRE(r.depth.at<float>(v, u) == Approx(2.0).margin(1e-6));
      ++covered;
    }
  }
  CHECK(covered == 64 * 48);
}

TEST_CASE("a box turned 30 degrees renders at the analytic ray-box depth", "[render]") {
  Scene scene;
  SceneBuilder b(scene);
  b.begin_object(3, "cabinet", {100, 100, 100});
  const Eigen::Vector3d pivot(3.0, -0.2, 0.0), lo(0, 0, 0), hi(0.8, 0.6, 1.0);
  const double yaw = 30 * M_PI / 180;
  b.set_placement(yaw, pivot);
  b.add_box(lo, hi, SceneBuilder::kAllFaces);
  Camera camera = test_camera(80, 60, 70);
  camera.camera_to_world = looking_along_x({0, 0, 0.5});
  const RenderBuffers r = render_scene(scene, camera);
  int hits = 0, mismatched_coverage = 0;
  double worst = 0;
  for (int v = 0; v < 60; ++v) {
    for (int u = 0; u < 80; ++u) {
      const double t =
          hit_box(camera.camera_to_world.block<3, 1>(0, 3), ray(camera, u, v), lo, hi, yaw, pivot);
      const bool rendered = r.face.at<int>(v, u) >= 0;
      if ((t > 0) != rendered) {
        ++mismatched_coverage;
        continue;
      }
      if (t > 0) {
        ++hits;
        worst = std::max(worst, std::abs(r.depth.at<float>(v, u) - t));
      }
    }
  }
  CHECK(hits > 300);
  CHECK(mismatched_coverage <= 2);  // only pixel centres within rounding of the silhouette
  CHECK(worst < 1e-5);
}

TEST_CASE("a finely tessellated sphere renders within its tessellation error", "[render]") {
  // Latitude-longitude sphere of radius 1 centred 4 m in front of the camera; its vertices lie
  // on the sphere, so the polyhedron is inside it and deeper by at most the chord sagitta.
  const int n_lat = 120, n_lon = 240;
  const double radius = 1.0;
  const Eigen::Vector3d centre(0, 0, 4);
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<std::int32_t, 3>> faces;
  for (int i = 0; i <= n_lat; ++i) {
    const double th = M_PI * i / n_lat;
    for (int j = 0; j < n_lon; ++j) {
      const double ph = 2 * M_PI * j / n_lon;
      vertices.push_back(
          (centre + radius * Eigen::Vector3d(std::sin(th) * std::cos(ph),
                                             std::sin(th) * std::sin(ph), std::cos(th)))
              .cast<float>());
    }
  }
  for (int i = 0; i < n_lat; ++i) {
    for (int j = 0; j < n_lon; ++j) {
      const int a = i * n_lon + j, b = i * n_lon + (j + 1) % n_lon;
      faces.push_back({a, b, b + n_lon});
      faces.push_back({a, b + n_lon, a + n_lon});
    }
  }
  Camera camera = test_camera(96, 96, 120);
  const RenderBuffers r = render_faces(vertices, faces, camera);
  const double step = M_PI / n_lat;
  const double sagitta = radius * (1 - std::cos(step));  // bound for both directions of a cell
  int checked = 0;
  for (int v = 0; v < 96; ++v) {
    for (int u = 0; u < 96; ++u) {
      const Eigen::Vector3d d = ray(camera, u, v);
      // Ray-sphere: |t d - c|^2 = R^2.
      const double a = d.squaredNorm(), bq = -2 * d.dot(centre),
                   c = centre.squaredNorm() - radius * radius;
      const double disc = bq * bq - 4 * a * c;
      if (disc <= 0) continue;
      const double t = (-bq - std::sqrt(disc)) / (2 * a);
      const Eigen::Vector3d normal = (t * d - centre).normalized();
      const double facing = -normal.dot(d.normalized());
      if (facing < 0.5) continue;  // near the silhouette the error along the ray grows
      REQUIRE(r.face.at<int>(v, u) >= 0);
      const double depth = r.depth.at<float>(v, u);
      CHECK(depth >= t - 1e-5);
      CHECK(depth <= t + 2 * sagitta / facing + 1e-5);
      ++checked;
    }
  }
  CHECK(checked > 1000);
}

TEST_CASE("every pixel of a two-box scene shows the object and class of the nearest box",
          "[render]") {
  Scene scene;
  SceneBuilder b(scene);
  const Eigen::Vector3d lo0(0, 0, 0), hi0(0.5, 0.5, 0.9), lo1(0, 0, 0), hi1(1.2, 0.8, 0.75);
  const Eigen::Vector3d p0(2.5, 0.1, 0), p1(3.2, -0.9, 0);
  const double yaw0 = 0.4, yaw1 = -0.2;
  b.begin_object(5, "chair", {200, 50, 50});
  b.set_placement(yaw0, p0);
  b.add_box(lo0, hi0, SceneBuilder::kAllFaces);
  b.begin_object(7, "table", {50, 200, 50});
  b.set_placement(yaw1, p1);
  b.add_box(lo1, hi1, SceneBuilder::kAllFaces);
  Camera camera = test_camera(80, 60, 60);
  camera.camera_to_world = looking_along_x({0, 0, 0.6});
  const RenderBuffers r = render_scene(scene, camera);
  int counts[3] = {0, 0, 0}, wrong = 0;
  for (int v = 0; v < 60; ++v) {
    for (int u = 0; u < 80; ++u) {
      const Eigen::Vector3d o = camera.camera_to_world.block<3, 1>(0, 3), d = ray(camera, u, v);
      const double t0 = hit_box(o, d, lo0, hi0, yaw0, p0), t1 = hit_box(o, d, lo1, hi1, yaw1, p1);
      int expected = -1;
      if (t0 > 0 && (t1 < 0 || t0 < t1)) expected = 0;
      if (t1 > 0 && (t0 < 0 || t1 < t0)) expected = 1;
      const int face = r.face.at<int>(v, u);
      const int object = face >= 0 ? scene.face_object[face] : -1;
      if (object != expected) {
        ++wrong;
        continue;
      }
      ++counts[expected + 1];
      if (object >= 0) CHECK(scene.objects[object].category == (object == 0 ? 5 : 7));
    }
  }
  CHECK(counts[1] > 100);  // chair pixels
  CHECK(counts[2] > 100);  // table pixels
  CHECK(counts[0] > 100);  // background
  CHECK(wrong <= 3);       // pixel centres within rounding of a silhouette
}

TEST_CASE("render_mesh_rgb pictures a coloured mesh with its colours and a background",
          "[render]") {
  Mesh mesh;
  mesh.vertices = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  mesh.colors = {{255, 0, 0}, {255, 0, 0}, {255, 0, 0}, {255, 0, 0}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  const Camera camera = overview_camera(mesh, 64, 48);
  const cv::Mat image = render_mesh_rgb(mesh, camera, {0, 0, 255});
  REQUIRE(image.type() == CV_8UC3);
  const cv::Vec3b centre = image.at<cv::Vec3b>(24, 32), corner = image.at<cv::Vec3b>(0, 0);
  CHECK(centre[0] > 100);  // red, shaded
  CHECK(centre[1] == 0);
  CHECK(centre[2] == 0);
  CHECK(corner == cv::Vec3b(0, 0, 255));  // the square does not fill the overview
  Mesh bare = mesh;
  bare.colors.clear();
  CHECK_THROWS_AS(render_mesh_rgb(bare, camera), std::invalid_argument);
}
