#include "simulation/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace pvdb::sim {

namespace {

using V3 = Eigen::Vector3d;

class Raster {
 public:
  Raster(const Camera& camera)
      : k_(camera.intrinsics),
        near_(camera.near),
        far_(camera.far),
        depth_(k_.height, k_.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity())),
        face_(k_.height, k_.width, CV_32S, cv::Scalar(-1)) {
    const Eigen::Matrix4d w2c = camera.camera_to_world.inverse();
    r_ = w2c.block<3, 3>(0, 0);
    t_ = w2c.block<3, 1>(0, 3);
  }

  V3 to_camera(const Eigen::Vector3f& p) const { return r_ * p.cast<double>() + t_; }

  // False when the box is certainly outside the view frustum.
  bool maybe_visible(const Eigen::AlignedBox3f& box) const {
    const double planes[6][4] = {{k_.fx, 0, k_.cx + 0.5, 0},               // u >= -0.5
                                 {-k_.fx, 0, k_.width - 0.5 - k_.cx, 0},   // u <= width - 0.5
                                 {0, k_.fy, k_.cy + 0.5, 0},               // v >= -0.5
                                 {0, -k_.fy, k_.height - 0.5 - k_.cy, 0},  // v <= height - 0.5
                                 {0, 0, 1, -near_},                        // z >= near
                                 {0, 0, -1, far_}};                        // z <= far
    V3 corners[8];
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3f p((c & 1) ? box.max().x() : box.min().x(),
                              (c & 2) ? box.max().y() : box.min().y(),
                              (c & 4) ? box.max().z() : box.min().z());
      corners[c] = to_camera(p);
    }
    for (const auto& pl : planes) {
      bool all_out = true;
      for (const V3& q : corners) {
        if (pl[0] * q.x() + pl[1] * q.y() + pl[2] * q.z() + pl[3] >= 0) {
          all_out = false;
          break;
        }
      }
      if (all_out) return false;
    }
    return true;
  }

  // Clips against z = near, then fills the one or two resulting triangles.
  void triangle(const V3& a, const V3& b, const V3& c, std::int32_t id) {
    const V3 in[3] = {a, b, c};
    if (a.z() >= near_ && b.z() >= near_ && c.z() >= near_) return fill(a, b, c, id);
    V3 poly[4];
    int n = 0;
    for (int i = 0; i < 3; ++i) {
      const V3& cur = in[i];
      const V3& next = in[(i + 1) % 3];
      const bool cur_in = cur.z() >= near_, next_in = next.z() >= near_;
      if (cur_in) poly[n++] = cur;
      if (cur_in != next_in)
        poly[n++] = cur + (next - cur) * ((near_ - cur.z()) / (next.z() - cur.z()));
    }
    for (int k = 1; k + 1 < n; ++k) fill(poly[0], poly[k], poly[k + 1], id);
  }

  RenderBuffers finish() {
    for (int v = 0; v < depth_.rows; ++v) {
      float* d = depth_.ptr<float>(v);
      for (int u = 0; u < depth_.cols; ++u) {
        if (!std::isfinite(d[u])) d[u] = 0.0f;
      }
    }
    return {depth_, face_};
  }

 private:
  // Coverage is decided on vertex positions snapped to 1/256 pixel with exact integer edge
  // functions, so the two triangles of a shared edge agree on every pixel centre (no cracks, no
  // double coverage); depth is interpolated from the unsnapped positions.
  void fill(const V3& p0, const V3& p1, const V3& p2, std::int32_t id) {
    constexpr double kSub = 256.0, kLimit = 2097152.0;  // 2^21 px keeps products within int64
    const V3* p[3] = {&p0, &p1, &p2};
    double u[3], v[3], iz[3];
    std::int64_t ui[3], vi[3];
    for (int k = 0; k < 3; ++k) {
      u[k] = std::clamp(k_.fx * p[k]->x() / p[k]->z() + k_.cx, -kLimit, kLimit);
      v[k] = std::clamp(k_.fy * p[k]->y() / p[k]->z() + k_.cy, -kLimit, kLimit);
      iz[k] = 1.0 / p[k]->z();
      ui[k] = std::llround(u[k] * kSub);
      vi[k] = std::llround(v[k] * kSub);
    }
    std::int64_t area = (ui[1] - ui[0]) * (vi[2] - vi[0]) - (vi[1] - vi[0]) * (ui[2] - ui[0]);
    if (area == 0) return;
    if (area < 0) {
      std::swap(u[1], u[2]), std::swap(v[1], v[2]), std::swap(iz[1], iz[2]);
      std::swap(ui[1], ui[2]), std::swap(vi[1], vi[2]);
      area = -area;
    }
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({u[0], u[1], u[2]}) - 0.01)));
    const int x1 =
        std::min(k_.width - 1, static_cast<int>(std::floor(std::max({u[0], u[1], u[2]}) + 0.01)));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({v[0], v[1], v[2]}) - 0.01)));
    const int y1 =
        std::min(k_.height - 1, static_cast<int>(std::floor(std::max({v[0], v[1], v[2]}) + 0.01)));
    if (x0 > x1 || y0 > y1) return;
    // Edge e runs from vertex e+1 to e+2 and is positive inside. A pixel centre exactly on an
    // edge belongs to the triangle only for "top-left" edges: a shared edge is traversed in
    // opposite directions by its two triangles, so exactly one of them takes the pixel.
    std::int64_t dxi[3], dyi[3];
    double ea[3], eb[3], ec[3];
    bool owns[3];
    for (int e = 0; e < 3; ++e) {
      const int i = (e + 1) % 3, j = (e + 2) % 3;
      dxi[e] = ui[j] - ui[i];
      dyi[e] = vi[j] - vi[i];
      owns[e] = dyi[e] > 0 || (dyi[e] == 0 && dxi[e] < 0);
      const double dx = u[j] - u[i], dy = v[j] - v[i];
      ea[e] = -dy;
      eb[e] = dx;
      ec[e] = dy * u[i] - dx * v[i];
    }
    const double area_d = ea[2] * u[2] + eb[2] * v[2] + ec[2];
    const float far = static_cast<float>(far_);
    for (int y = y0; y <= y1; ++y) {
      float* drow = depth_.ptr<float>(y);
      std::int32_t* frow = face_.ptr<std::int32_t>(y);
      const std::int64_t py = static_cast<std::int64_t>(y) * 256;
      for (int x = x0; x <= x1; ++x) {
        const std::int64_t px = static_cast<std::int64_t>(x) * 256;
        bool inside = true;
        std::int64_t wi[3];
        for (int e = 0; e < 3; ++e) {
          const int i = (e + 1) % 3;
          wi[e] = dxi[e] * (py - vi[i]) - dyi[e] * (px - ui[i]);
          if (wi[e] < 0 || (wi[e] == 0 && !owns[e])) {
            inside = false;
            break;
          }
        }
        if (!inside) continue;
        double z;
        if (area_d > 0) {
          double w[3];
          for (int e = 0; e < 3; ++e) w[e] = ea[e] * x + eb[e] * y + ec[e];
          z = area_d / (w[0] * iz[0] + w[1] * iz[1] + w[2] * iz[2]);
        } else {  // a sliver whose unsnapped orientation differs: use the snapped weights
          z = static_cast<double>(area) / (wi[0] * iz[0] + wi[1] * iz[1] + wi[2] * iz[2]);
        }
        const float zf = static_cast<float>(z);
        if (zf > 0 && zf < drow[x] && zf <= far) {
          drow[x] = zf;
          frow[x] = id;
        }
      }
    }
  }

  Intrinsics k_;
  double near_, far_;
  cv::Mat depth_, face_;
  Eigen::Matrix3d r_;
  V3 t_;
};

}  // namespace

RenderBuffers render_scene(const Scene& scene, const Camera& camera) {
  Raster raster(camera);
  for (const SceneChunk& chunk : scene.chunks) {
    if (!raster.maybe_visible(chunk.bounds)) continue;
    for (int f = chunk.first_face; f < chunk.first_face + chunk.face_count; ++f) {
      const auto& t = scene.faces[f];
      raster.triangle(raster.to_camera(scene.vertices[t[0]]),
                      raster.to_camera(scene.vertices[t[1]]),
                      raster.to_camera(scene.vertices[t[2]]), f);
    }
  }
  return raster.finish();
}

RenderBuffers render_faces(const std::vector<Eigen::Vector3f>& vertices,
                           const std::vector<std::array<std::int32_t, 3>>& faces,
                           const Camera& camera) {
  Raster raster(camera);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const auto& t = faces[f];
    raster.triangle(raster.to_camera(vertices[t[0]]), raster.to_camera(vertices[t[1]]),
                    raster.to_camera(vertices[t[2]]), static_cast<std::int32_t>(f));
  }
  return raster.finish();
}

cv::Mat shade(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Rgb>& colors,
              const std::vector<std::array<std::int32_t, 3>>& faces, const Camera& camera,
              const RenderBuffers& buffers, const Eigen::Vector3d& light, Rgb background) {
  const Intrinsics& k = camera.intrinsics;
  const Eigen::Matrix3d r = camera.camera_to_world.block<3, 3>(0, 0);
  const V3 centre = camera.camera_to_world.block<3, 1>(0, 3);
  const V3 l = light.normalized();
  cv::Mat image(k.height, k.width, CV_8UC3);
  for (int y = 0; y < k.height; ++y) {
    const std::int32_t* frow = buffers.face.ptr<std::int32_t>(y);
    const float* drow = buffers.depth.ptr<float>(y);
    cv::Vec3b* out = image.ptr<cv::Vec3b>(y);
    for (int x = 0; x < k.width; ++x) {
      if (frow[x] < 0) {
        out[x] = {background[0], background[1], background[2]};
        continue;
      }
      const auto& t = faces[frow[x]];
      const V3 a = vertices[t[0]].cast<double>(), b = vertices[t[1]].cast<double>(),
               c = vertices[t[2]].cast<double>();
      const V3 p =
          centre + r * V3((x - k.cx) / k.fx * drow[x], (y - k.cy) / k.fy * drow[x], drow[x]);
      V3 n = (b - a).cross(c - a);
      const double twice_area = n.norm();
      if (twice_area > 0) n /= twice_area;
      if (n.dot(centre - p) < 0) n = -n;
      // Barycentric weights of the surface point, clamped onto the triangle.
      double wa = std::max(0.0, (b - p).cross(c - p).norm() / std::max(twice_area, 1e-30));
      double wb = std::max(0.0, (c - p).cross(a - p).norm() / std::max(twice_area, 1e-30));
      double wc = std::max(0.0, 1.0 - wa - wb);
      const double sum = wa + wb + wc;
      wa /= sum, wb /= sum, wc /= sum;
      const double lit = 0.45 + 0.55 * std::max(0.0, n.dot(l));
      for (int ch = 0; ch < 3; ++ch) {
        const double value = wa * colors[t[0]][ch] + wb * colors[t[1]][ch] + wc * colors[t[2]][ch];
        out[x][ch] = static_cast<std::uint8_t>(std::clamp(std::lround(value * lit), 0l, 255l));
      }
    }
  }
  return image;
}

cv::Mat render_mesh_rgb(const Mesh& mesh, const Camera& camera, Rgb background) {
  if (mesh.colors.size() != mesh.vertices.size()) {
    throw std::invalid_argument("render_mesh_rgb: the mesh needs one colour per vertex");
  }
  const RenderBuffers buffers = render_faces(mesh.vertices, mesh.faces, camera);
  const Eigen::Matrix3d r = camera.camera_to_world.block<3, 3>(0, 0);
  const V3 light = r * V3(-0.4, -0.6, -1.0);  // from the camera's upper left, towards the scene
  return shade(mesh.vertices, mesh.colors, mesh.faces, camera, buffers, light, background);
}

Camera overview_camera(const Mesh& mesh, int width, int height) {
  Eigen::AlignedBox3d box;
  for (const auto& v : mesh.vertices) box.extend(v.cast<double>());
  if (box.isEmpty()) box.extend(V3::Zero());
  Camera camera;
  const double f = 0.9 * width;
  camera.intrinsics = {f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height};
  const double yaw = M_PI / 4,
               pitch = -40.0 * M_PI / 180;  // from the (-x, -y) corner towards +x +y
  const V3 forward(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                   std::sin(pitch));
  const V3 right = forward.cross(V3::UnitZ()).normalized();
  const V3 down = forward.cross(right);
  // Distance so that the bounding sphere fits the narrower field of view.
  const double radius = std::max(0.5 * box.sizes().norm(), 0.1);
  const double half_fov = std::atan(std::min(width, height) / (2.0 * f));
  const double distance = radius / std::sin(half_fov);
  camera.camera_to_world.block<3, 1>(0, 0) = right;
  camera.camera_to_world.block<3, 1>(0, 1) = down;
  camera.camera_to_world.block<3, 1>(0, 2) = forward;
  camera.camera_to_world.block<3, 1>(0, 3) = box.center() - forward * distance;
  camera.near = std::max(0.01, distance - radius) * 0.5;
  camera.far = distance + 2 * radius;
  return camera;
}

}  // namespace pvdb::sim
