#pragma once
// Exact depth images of analytic scenes for tests: a pinhole camera ray-casts planes, spheres
// and axis-aligned boxes; every pixel also reports which primitive it hit.
#include <cmath>
#include <limits>
#include <map>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "io/camera.h"
#include "io/segmentation.h"

namespace pvdb::testing {

struct Primitive {
  enum Kind { kPlane, kSphere, kBox } kind = kPlane;
  Eigen::Vector3d a = Eigen::Vector3d::Zero();  // plane point / sphere centre / box min
  Eigen::Vector3d b = Eigen::Vector3d::UnitZ(); // plane normal / (radius, -, -) / box max
  int id = 1;

  // Distance along the unit ray (o, d) to the first hit in front, or +inf.
  double hit(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
    const double inf = std::numeric_limits<double>::infinity();
    if (kind == kPlane) {
      const double den = b.dot(d);
      if (std::abs(den) < 1e-12) return inf;
      const double t = b.dot(a - o) / den;
      return t > 1e-9 ? t : inf;
    }
    if (kind == kSphere) {
      const Eigen::Vector3d oc = o - a;
      const double r = b.x(), bq = oc.dot(d), c = oc.squaredNorm() - r * r, disc = bq * bq - c;
      if (disc < 0) return inf;
      const double s = std::sqrt(disc);
      const double t0 = -bq - s, t1 = -bq + s;
      return t0 > 1e-9 ? t0 : (t1 > 1e-9 ? t1 : inf);
    }
    double tmin = -inf, tmax = inf;
    for (int i = 0; i < 3; ++i) {
      if (std::abs(d[i]) < 1e-15) {
        if (o[i] < a[i] || o[i] > b[i]) return inf;
        continue;
      }
      double t0 = (a[i] - o[i]) / d[i], t1 = (b[i] - o[i]) / d[i];
      if (t0 > t1) std::swap(t0, t1);
      tmin = std::max(tmin, t0);
      tmax = std::min(tmax, t1);
    }
    if (tmax < tmin) return inf;
    if (tmin > 1e-9) return tmin;
    return tmax > 1e-9 ? tmax : inf;  // camera inside the box: its far wall
  }
};

inline Intrinsics test_camera(int width = 160, int height = 120) {
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.fx = k.fy = 0.9 * width;
  k.cx = (width - 1) / 2.0;
  k.cy = (height - 1) / 2.0;
  return k;
}

// Camera-to-world pose at `eye` looking at `target` (OpenCV axes: x right, y down, z forward).
inline Eigen::Matrix4d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                               const Eigen::Vector3d& up = Eigen::Vector3d(0, 0, 1)) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) x = z.cross(Eigen::Vector3d(0, 1, 0));
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 1>(0, 0) = x;
  T.block<3, 1>(0, 1) = y;
  T.block<3, 1>(0, 2) = z;
  T.block<3, 1>(0, 3) = eye;
  return T;
}

struct Rendered {
  cv::Mat depth;  // CV_32F metres (z, not ray length), 0 = no hit
  cv::Mat ids;    // CV_32S primitive id, 0 = no hit
};

inline Rendered render(const std::vector<Primitive>& scene, const Intrinsics& k,
                       const Eigen::Matrix4d& camera_to_world) {
  Rendered r{cv::Mat(k.height, k.width, CV_32F, cv::Scalar(0)), cv::Mat(k.height, k.width, CV_32S, cv::Scalar(0))};
  const Eigen::Matrix3d R = camera_to_world.topLeftCorner<3, 3>();
  const Eigen::Vector3d o = camera_to_world.topRightCorner<3, 1>();
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d ray_c((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
      const Eigen::Vector3d d = (R * ray_c).normalized();
      double best = std::numeric_limits<double>::infinity();
      int id = 0;
      for (const auto& p : scene) {
        const double t = p.hit(o, d);
        if (t < best) best = t, id = p.id;
      }
      if (id == 0) continue;
      r.depth.at<float>(v, u) = static_cast<float>(best / ray_c.norm());
      r.ids.at<int>(v, u) = id;
    }
  return r;
}

// A 2D panoptic segmentation of a rendered frame: pixels showing primitive p get segment index
// segment_of_primitive.at(p); misses and unlisted primitives are void (-1).
inline SegmentationFrame segment_by_primitive(const Rendered& r,
                                              const std::map<int, int>& segment_of_primitive,
                                              std::vector<Segment> segments) {
  SegmentationFrame seg;
  seg.segment_index = cv::Mat(r.ids.rows, r.ids.cols, CV_32S, cv::Scalar(-1));
  for (int v = 0; v < r.ids.rows; ++v)
    for (int u = 0; u < r.ids.cols; ++u) {
      const auto it = segment_of_primitive.find(r.ids.at<int>(v, u));
      if (it != segment_of_primitive.end()) seg.segment_index.at<int>(v, u) = it->second;
    }
  seg.segments = std::move(segments);
  return seg;
}

}  // namespace pvdb::testing
