#include "simulation/scene.h"

#include <algorithm>
#include <cmath>

namespace pvdb::sim {

int SceneBuilder::begin_object(int category, const std::string& raw_category, Rgb color) {
  SceneObject object;
  object.category = category;
  object.raw_category = raw_category;
  object.color = color;
  scene_.objects.push_back(object);
  object_ = static_cast<int>(scene_.objects.size()) - 1;
  return object_;
}

void SceneBuilder::set_placement(double yaw, const Eigen::Vector3d& translation) {
  rotation_ = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  translation_ = translation;
}

int SceneBuilder::add_vertex(const Eigen::Vector3d& p, Rgb color) {
  scene_.vertices.push_back(p.cast<float>());
  scene_.colors.push_back(color);
  scene_.vertex_object.push_back(object_);
  scene_.vertex_segment.push_back(segment_);
  scene_.objects[object_].bounds.extend(p);
  return static_cast<int>(scene_.vertices.size()) - 1;
}

void SceneBuilder::add_face(int a, int b, int c) {
  scene_.faces.push_back({a, b, c});
  scene_.face_object.push_back(object_);
}

void SceneBuilder::close_chunk() {
  const int end = static_cast<int>(scene_.faces.size());
  if (end == chunk_first_face_) return;
  SceneChunk chunk;
  chunk.first_face = chunk_first_face_;
  chunk.face_count = end - chunk_first_face_;
  for (int f = chunk.first_face; f < end; ++f) {
    for (int k = 0; k < 3; ++k) chunk.bounds.extend(scene_.vertices[scene_.faces[f][k]]);
  }
  scene_.chunks.push_back(chunk);
  chunk_first_face_ = end;
}

void SceneBuilder::grid_quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u,
                             const Eigen::Vector3d& v, Rgb color) {
  const double lu = u.norm(), lv = v.norm();
  const int tiles_u = std::max(1, static_cast<int>(std::ceil(lu / chunk_size_ - 1e-9)));
  const int tiles_v = std::max(1, static_cast<int>(std::ceil(lv / chunk_size_ - 1e-9)));
  const int nu = std::max(1, static_cast<int>(std::ceil(lu / tiles_u / spacing_ - 1e-9)));
  const int nv = std::max(1, static_cast<int>(std::ceil(lv / tiles_v / spacing_ - 1e-9)));
  for (int tv = 0; tv < tiles_v; ++tv) {
    for (int tu = 0; tu < tiles_u; ++tu) {
      const int first = static_cast<int>(scene_.vertices.size());
      for (int j = 0; j <= nv; ++j) {
        for (int i = 0; i <= nu; ++i) {
          const double s = (tu + static_cast<double>(i) / nu) / tiles_u;
          const double t = (tv + static_cast<double>(j) / nv) / tiles_v;
          add_vertex(origin + s * u + t * v, color);
        }
      }
      for (int j = 0; j < nv; ++j) {
        for (int i = 0; i < nu; ++i) {
          const int a = first + j * (nu + 1) + i;
          add_face(a, a + 1, a + nu + 2);
          add_face(a, a + nu + 2, a + nu + 1);
        }
      }
      close_chunk();
    }
  }
}

void SceneBuilder::add_quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u,
                            const Eigen::Vector3d& v, Rgb color) {
  segment_ = scene_.segment_count++;
  const Eigen::Vector3d o = place(origin);
  grid_quad(o, rotation_ * u, rotation_ * v, color);
}

void SceneBuilder::add_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, unsigned faces) {
  add_box(lo, hi, faces, scene_.objects[object_].color);
}

void SceneBuilder::add_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, unsigned faces,
                           Rgb color) {
  segment_ = scene_.segment_count++;
  const Eigen::Vector3d d = hi - lo;
  const Eigen::Vector3d ex = rotation_ * Eigen::Vector3d(d.x(), 0, 0);
  const Eigen::Vector3d ey = rotation_ * Eigen::Vector3d(0, d.y(), 0);
  const Eigen::Vector3d ez = rotation_ * Eigen::Vector3d(0, 0, d.z());
  const Eigen::Vector3d o = place(lo);
  // Each face is wound so that u x v points out of the box.
  if (faces & kMinX) grid_quad(o, ez, ey, color);
  if (faces & kMaxX) grid_quad(o + ex, ey, ez, color);
  if (faces & kMinY) grid_quad(o, ex, ez, color);
  if (faces & kMaxY) grid_quad(o + ey, ez, ex, color);
  if (faces & kMinZ) grid_quad(o, ey, ex, color);
  if (faces & kMaxZ) grid_quad(o + ez, ex, ey, color);
}

void SceneBuilder::add_cylinder(const Eigen::Vector3d& base, double radius, double height,
                                bool top_cap, bool bottom_cap, Rgb color) {
  segment_ = scene_.segment_count++;
  const int n = std::max(8, static_cast<int>(std::ceil(2 * M_PI * radius / spacing_)));
  const int rows = std::max(1, static_cast<int>(std::ceil(height / spacing_)));
  const int rings = std::max(1, static_cast<int>(std::ceil(radius / spacing_)));
  auto ring_point = [&](double r, int i, double z) {
    const double a = 2 * M_PI * i / n;
    return place(base + Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z));
  };
  const int first = static_cast<int>(scene_.vertices.size());
  for (int j = 0; j <= rows; ++j) {
    for (int i = 0; i < n; ++i) add_vertex(ring_point(radius, i, height * j / rows), color);
  }
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = first + j * n + i, b = first + j * n + (i + 1) % n;
      add_face(a, b, b + n);
      add_face(a, b + n, a + n);
    }
  }
  auto cap = [&](double z, bool up) {
    const int centre = add_vertex(place(base + Eigen::Vector3d(0, 0, z)), color);
    const int ring0 = static_cast<int>(scene_.vertices.size());
    for (int k = 1; k <= rings; ++k) {
      for (int i = 0; i < n; ++i) add_vertex(ring_point(radius * k / rings, i, z), color);
    }
    for (int i = 0; i < n; ++i) {
      const int a = ring0 + i, b = ring0 + (i + 1) % n;
      up ? add_face(centre, a, b) : add_face(centre, b, a);
    }
    for (int k = 1; k < rings; ++k) {
      for (int i = 0; i < n; ++i) {
        const int a = ring0 + (k - 1) * n + i, b = ring0 + (k - 1) * n + (i + 1) % n;
        up ? (add_face(a, b + n, b), add_face(a, a + n, b + n))
           : (add_face(a, b, b + n), add_face(a, b + n, a + n));
      }
    }
  };
  if (top_cap) cap(height, true);
  if (bottom_cap) cap(0.0, false);
  close_chunk();
}

}  // namespace pvdb::sim
