#include "simulation/lidar.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace pvdb::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kEpsilon = 1e-9;

// Entry distance of the ray into a yawed box, or +inf (rays starting inside are ignored).
double hit_box(const StreetPrimitive& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double c = std::cos(b.yaw), s = std::sin(b.yaw);
  const double px = o.x() - b.cx, py = o.y() - b.cy;
  const double lo[3] = {c * px + s * py, -s * px + c * py, o.z()};
  const double ld[3] = {c * d.x() + s * d.y(), -s * d.x() + c * d.y(), d.z()};
  const double min[3] = {-b.hx, -b.hy, b.z0}, max[3] = {b.hx, b.hy, b.z1};
  double t0 = -std::numeric_limits<double>::infinity(),
         t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(ld[a]) < 1e-15) {
      if (lo[a] < min[a] || lo[a] > max[a]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (min[a] - lo[a]) / ld[a], tb = (max[a] - lo[a]) / ld[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 && t0 > kEpsilon ? t0 : std::numeric_limits<double>::infinity();
}

// Entry distance into a vertical cylinder (side or caps), or +inf.
double hit_cylinder(const StreetPrimitive& cy, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double best = std::numeric_limits<double>::infinity();
  const double px = o.x() - cy.cx, py = o.y() - cy.cy, r2 = cy.radius * cy.radius;
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-18) {
    const double b = px * d.x() + py * d.y(), c = px * px + py * py - r2;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double t = (-b - std::sqrt(disc)) / a;  // entry through the side
      const double z = o.z() + t * d.z();
      if (t > kEpsilon && z >= cy.z0 && z <= cy.z1) best = t;
    }
  }
  if (std::abs(d.z()) > 1e-15) {
    for (const double zc : {cy.z0, cy.z1}) {
      if ((zc == cy.z1) != (d.z() < 0)) continue;  // a cap faces the ray only from outside
      const double t = (zc - o.z()) / d.z();
      const double x = px + t * d.x(), y = py + t * d.y();
      if (t > kEpsilon && t < best && x * x + y * y <= r2) best = t;
    }
  }
  return best;
}

// SplitMix64 of a key: the noise of one ray, independent of the order rays are made in.
std::uint64_t mix(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double unit(std::uint64_t bits) {
  return static_cast<double>(bits >> 11) * (1.0 / 9007199254740992.0);
}

float base_reflectance(int semantic) {
  switch (semantic) {
    case kitti::kRoad:
      return 0.22f;
    case kitti::kSidewalk:
      return 0.30f;
    case kitti::kTerrain:
      return 0.38f;
    case kitti::kBuilding:
      return 0.32f;
    case kitti::kVegetation:
      return 0.45f;
    case kitti::kTrunk:
      return 0.35f;
    case kitti::kPole:
      return 0.50f;
    case kitti::kTrafficSign:
      return 0.90f;
    case kitti::kFence:
      return 0.40f;
    case kitti::kCar:
      return 0.55f;
    case kitti::kTruck:
      return 0.50f;
    default:
      return 0.30f;
  }
}

}  // namespace

StreetRaycaster::StreetRaycaster(const StreetScene& scene, double cell)
    : scene_(scene), cell_(cell) {
  Eigen::AlignedBox2d bounds = scene.bounds;
  if (bounds.isEmpty())
    bounds = Eigen::AlignedBox2d(Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, 1));
  lo_ = bounds.min() - Eigen::Vector2d(cell, cell);
  nx_ = static_cast<int>(std::ceil((bounds.max().x() + cell - lo_.x()) / cell));
  ny_ = static_cast<int>(std::ceil((bounds.max().y() + cell - lo_.y()) / cell));
  // Two passes (count, fill) of every item over the cells its footprint overlaps.
  auto fill = [&](auto footprint_of, std::size_t count, std::vector<std::uint32_t>& first,
                  std::vector<std::uint32_t>& items) {
    first.assign(static_cast<std::size_t>(nx_) * ny_ + 1, 0);
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<std::uint32_t> cursor;
      if (pass == 1) {
        for (std::size_t c = 1; c < first.size(); ++c) first[c] += first[c - 1];
        items.resize(first.back());
        cursor.assign(first.begin(), first.end() - 1);
      }
      for (std::size_t i = 0; i < count; ++i) {
        const Eigen::AlignedBox2d f = footprint_of(i);
        const int x0 = std::max(0, static_cast<int>((f.min().x() - lo_.x()) / cell_));
        const int y0 = std::max(0, static_cast<int>((f.min().y() - lo_.y()) / cell_));
        const int x1 = std::min(nx_ - 1, static_cast<int>((f.max().x() - lo_.x()) / cell_));
        const int y1 = std::min(ny_ - 1, static_cast<int>((f.max().y() - lo_.y()) / cell_));
        for (int y = y0; y <= y1; ++y)
          for (int x = x0; x <= x1; ++x) {
            const std::size_t c = static_cast<std::size_t>(y) * nx_ + x;
            if (pass == 0)
              ++first[c + 1];
            else
              items[cursor[c]++] = static_cast<std::uint32_t>(i);
          }
      }
    }
  };
  fill([&](std::size_t i) { return scene.primitives[i].footprint(); }, scene.primitives.size(),
       first_, items_);
  fill([&](std::size_t i) { return scene.roads[i]; }, scene.roads.size(), road_first_, road_items_);
}

int StreetRaycaster::ground_object(const Eigen::Vector2d& p) const {
  const int x = static_cast<int>(std::floor((p.x() - lo_.x()) / cell_));
  const int y = static_cast<int>(std::floor((p.y() - lo_.y()) / cell_));
  if (x < 0 || y < 0 || x >= nx_ || y >= ny_) return kGroundTerrain;
  const std::size_t c = static_cast<std::size_t>(y) * nx_ + x;
  for (std::uint32_t k = road_first_[c]; k < road_first_[c + 1]; ++k)
    if (scene_.roads[road_items_[k]].contains(p)) return kGroundRoad;
  return kGroundTerrain;
}

RayHit StreetRaycaster::cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                             double max_range) const {
  RayHit hit;
  double best = max_range;
  bool ground = false;
  if (d.z() < -1e-15) {
    const double t = -o.z() / d.z();
    if (t > kEpsilon && t <= best) best = t, ground = true;
  }
  int best_primitive = -1;
  // 2D DDA over the cells from the origin (which must lie inside the grid) up to `best`.
  double gx = (o.x() - lo_.x()) / cell_, gy = (o.y() - lo_.y()) / cell_;
  int x = static_cast<int>(std::floor(gx)), y = static_cast<int>(std::floor(gy));
  if (x >= 0 && y >= 0 && x < nx_ && y < ny_) {
    const int sx = d.x() > 0 ? 1 : -1, sy = d.y() > 0 ? 1 : -1;
    const double inf = std::numeric_limits<double>::infinity();
    const double dx = std::abs(d.x()) > 1e-15 ? cell_ / std::abs(d.x()) : inf;
    const double dy = std::abs(d.y()) > 1e-15 ? cell_ / std::abs(d.y()) : inf;
    double tx = std::abs(d.x()) > 1e-15 ? (d.x() > 0 ? (x + 1 - gx) : (gx - x)) * dx : inf;
    double ty = std::abs(d.y()) > 1e-15 ? (d.y() > 0 ? (y + 1 - gy) : (gy - y)) * dy : inf;
    for (;;) {
      const std::size_t c = static_cast<std::size_t>(y) * nx_ + x;
      for (std::uint32_t k = first_[c]; k < first_[c + 1]; ++k) {
        const std::uint32_t i = items_[k];
        const StreetPrimitive& p = scene_.primitives[i];
        const double t = p.kind == StreetPrimitive::kBox ? hit_box(p, o, d) : hit_cylinder(p, o, d);
        // Ties (coincident faces) go to the lower primitive index, whatever the cell order.
        if (t < best ||
            (t == best && best_primitive >= 0 && static_cast<int>(i) < best_primitive)) {
          best = t, best_primitive = static_cast<int>(i), ground = false;
        }
      }
      const double t_exit = std::min(tx, ty);
      if (t_exit >= best) break;
      if (tx < ty) {
        x += sx, tx += dx;
      } else {
        y += sy, ty += dy;
      }
      if (x < 0 || y < 0 || x >= nx_ || y >= ny_) break;
    }
  }
  if (best_primitive >= 0) {
    hit.range = best, hit.object = scene_.primitives[best_primitive].object;
  } else if (ground) {
    hit.range = best, hit.object = ground_object((o + best * d).head<2>());
  }
  return hit;
}

LidarModel LidarModel::hdl64e() {
  LidarModel m;
  for (int i = 0; i < 32; ++i) m.elevations.push_back(2.0 - i * (2.0 + 8.33) / 31.0);
  for (int i = 0; i < 32; ++i) m.elevations.push_back(-8.83 - i * (24.8 - 8.83) / 31.0);
  return m;
}

Eigen::Vector3d lidar_ray(const LidarModel& model, int beam, int step) {
  const double el = model.elevations[beam] * kPi / 180.0;
  const double az = 2.0 * kPi * step / model.azimuth_steps;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

std::vector<LidarPoint> lidar_scan(const StreetRaycaster& caster, const StreetScene& scene,
                                   const LidarModel& model, const Eigen::Matrix4d& sensor_to_world,
                                   std::uint64_t seed, int scan) {
  const int beams = static_cast<int>(model.elevations.size());
  const int steps = model.azimuth_steps;
  std::vector<LidarPoint> slots(static_cast<std::size_t>(beams) * steps);
  const Eigen::Matrix3d r = sensor_to_world.topLeftCorner<3, 3>();
  const Eigen::Vector3d origin = sensor_to_world.topRightCorner<3, 1>();
  const std::uint64_t scan_key = mix(mix(seed ^ 0x4C494441ull) + static_cast<std::uint64_t>(scan));
  tbb::parallel_for(tbb::blocked_range<int>(0, steps, 16), [&](const tbb::blocked_range<int>& rg) {
    for (int step = rg.begin(); step != rg.end(); ++step) {
      for (int beam = 0; beam < beams; ++beam) {
        LidarPoint& out = slots[static_cast<std::size_t>(step) * beams + beam];
        const Eigen::Vector3d ray = lidar_ray(model, beam, step);
        const RayHit hit = caster.cast(origin, r * ray, model.max_range);
        if (hit.object < 0) continue;
        const std::uint64_t key = mix(scan_key + static_cast<std::uint64_t>(step) * beams + beam);
        const double u_drop = unit(mix(key ^ 1)), u1 = unit(mix(key ^ 2)), u2 = unit(mix(key ^ 3));
        const double q = hit.range / model.max_range;
        if (u_drop < model.dropout + 0.1 * q * q) continue;
        const double gauss = std::sqrt(-2.0 * std::log(1.0 - u1)) * std::cos(2 * kPi * u2);
        const double measured = hit.range + model.range_noise * gauss;
        out.object = hit.object;
        out.exact = origin + hit.range * (r * ray);
        out.sensor = (measured * ray).cast<float>();
        const float refl = base_reflectance(scene.objects[hit.object].semantic) +
                           static_cast<float>(0.1 * (unit(mix(key ^ 4)) - 0.5));
        out.reflectance = std::clamp(refl, 0.0f, 1.0f);
      }
    }
  });
  std::vector<LidarPoint> points;
  points.reserve(slots.size());
  for (const LidarPoint& p : slots)
    if (p.object >= 0) points.push_back(p);
  return points;
}

}  // namespace pvdb::sim
