#pragma once
// Analytic range scans for point-frame tests: a room (the inside of an axis-aligned box) with
// solid boxes in it, seen by a spinning sensor; every point carries the labels of what it hit.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace pvdb::testing {

struct Box {
  Eigen::Vector3d lo, hi;
  int category = 0, instance = 0;  // labels of the points that hit it
};

// The points of one scan in world coordinates, with the labels of the box each hit.
struct Scan {
  std::vector<Eigen::Vector3d> world;
  std::vector<int> category, instance;
};

// A room (the inside of `room`) with solid boxes in it, seen by a spinning sensor at `origin`:
// rays every `step` degrees of azimuth and elevation (elevation within +-`max_elevation`).
inline Scan scan_scene(const Box& room, const std::vector<Box>& objects,
                       const Eigen::Vector3d& origin, double step, double max_elevation) {
  Scan scan;
  const double deg = M_PI / 180;
  for (double el = -max_elevation; el <= max_elevation + 1e-9; el += step) {
    for (double az = 0; az < 360 - 1e-9; az += step) {
      const Eigen::Vector3d dir(std::cos(el * deg) * std::cos(az * deg),
                                std::cos(el * deg) * std::sin(az * deg), std::sin(el * deg));
      double t_exit = std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        if (dir[a] > 1e-12) t_exit = std::min(t_exit, (room.hi[a] - origin[a]) / dir[a]);
        if (dir[a] < -1e-12) t_exit = std::min(t_exit, (room.lo[a] - origin[a]) / dir[a]);
      }
      double t = t_exit;
      const Box* hit = &room;
      for (const Box& b : objects) {
        double t0 = 0, t1 = t;
        for (int a = 0; a < 3 && t0 <= t1; ++a) {
          if (std::abs(dir[a]) < 1e-12) {
            if (origin[a] < b.lo[a] || origin[a] > b.hi[a]) t0 = t1 + 1;
            continue;
          }
          double ta = (b.lo[a] - origin[a]) / dir[a], tb = (b.hi[a] - origin[a]) / dir[a];
          if (ta > tb) std::swap(ta, tb);
          t0 = std::max(t0, ta);
          t1 = std::min(t1, tb);
        }
        if (t0 <= t1 && t0 > 0 && t0 < t) {
          t = t0;
          hit = &b;
        }
      }
      scan.world.push_back(origin + dir * t);
      scan.category.push_back(hit->category);
      scan.instance.push_back(hit->instance);
    }
  }
  return scan;
}

}  // namespace pvdb::testing
