#include "simulation/street_scene.h"

#include <algorithm>
#include <cmath>

#include "io/error.h"
#include "simulation/random.h"

namespace pvdb::sim {

namespace kitti {
bool is_thing(int raw) {
  return raw == kCar || raw == kBicycle || raw == kMotorcycle || raw == kTruck || raw == kPerson ||
         raw == kBicyclist;
}
}  // namespace kitti

StreetSize parse_street_size(const std::string& text) {
  if (text == "street") return StreetSize::kStreet;
  if (text == "town") return StreetSize::kTown;
  throw InputError("--size", "unknown LiDAR scene size '" + text + "' (expected street or town)");
}

Eigen::AlignedBox2d StreetPrimitive::footprint() const {
  if (kind == kCylinder)
    return {Eigen::Vector2d(cx - radius, cy - radius), Eigen::Vector2d(cx + radius, cy + radius)};
  const double c = std::abs(std::cos(yaw)), s = std::abs(std::sin(yaw));
  const double ex = c * hx + s * hy, ey = s * hx + c * hy;
  return {Eigen::Vector2d(cx - ex, cy - ey), Eigen::Vector2d(cx + ex, cy + ey)};
}

double StreetScene::route_length() const {
  double total = 0;
  for (const RoutePiece& p : route) total += p.length;
  return total;
}

namespace {
constexpr double kLaneOffset = 1.75;  // right of the centre line
constexpr double kRoadHalfWidth = 5.0, kSidewalk = 3.0, kKerb = 0.15;
constexpr double kPi = 3.14159265358979323846;
}  // namespace

void StreetScene::route_at(double s, Eigen::Vector2d& position, double& heading) const {
  s = std::max(0.0, s);
  std::size_t i = 0;
  while (i + 1 < route.size() && s > route[i].length) s -= route[i++].length;
  const RoutePiece& p = route[i];
  s = std::min(s, p.length);
  heading = p.heading + p.curvature * s;
  if (p.curvature == 0) {
    position = p.start + s * Eigen::Vector2d(std::cos(p.heading), std::sin(p.heading));
  } else {
    const double k = p.curvature;
    position = p.start + Eigen::Vector2d((std::sin(heading) - std::sin(p.heading)) / k,
                                         -(std::cos(heading) - std::cos(p.heading)) / k);
  }
  position += kLaneOffset * Eigen::Vector2d(std::sin(heading), -std::cos(heading));
}

namespace {

enum StuffObject {
  kRoadObj,
  kTerrainObj,
  kSidewalkObj,
  kBuildingObj,
  kFenceObj,
  kVegObj,
  kTrunkObj,
  kPoleObj,
  kSignObj,
  kStuffCount
};

class Builder {
 public:
  Builder(StreetScene& scene, std::uint64_t seed) : s_(scene), rng_(stream_seed(seed, 101)) {
    const int stuff[kStuffCount] = {kitti::kRoad,     kitti::kTerrain, kitti::kSidewalk,
                                    kitti::kBuilding, kitti::kFence,   kitti::kVegetation,
                                    kitti::kTrunk,    kitti::kPole,    kitti::kTrafficSign};
    for (int c : stuff) s_.objects.push_back({c, 0});
  }

  int thing(int semantic) {
    s_.objects.push_back({semantic, ++things_});
    return static_cast<int>(s_.objects.size()) - 1;
  }
  void box(int object, const Eigen::Vector2d& c, double yaw, double hx, double hy, double z0,
           double z1) {
    StreetPrimitive p;
    p.kind = StreetPrimitive::kBox;
    p.cx = c.x(), p.cy = c.y(), p.yaw = yaw, p.hx = hx, p.hy = hy, p.z0 = z0, p.z1 = z1;
    p.object = object;
    s_.primitives.push_back(p);
  }
  void cylinder(int object, const Eigen::Vector2d& c, double r, double z0, double z1) {
    StreetPrimitive p;
    p.kind = StreetPrimitive::kCylinder;
    p.cx = c.x(), p.cy = c.y(), p.radius = r, p.z0 = z0, p.z1 = z1;
    p.object = object;
    s_.primitives.push_back(p);
  }

  // Vehicles: things, footprint centre c, heading yaw.
  void car(const Eigen::Vector2d& c, double yaw) {
    const int o = thing(kitti::kCar);
    const Eigen::Vector2d ax(std::cos(yaw), std::sin(yaw));
    const double len = rng_.uniform(4.0, 4.8), wid = rng_.uniform(1.7, 1.9);
    box(o, c, yaw, len / 2, wid / 2, 0.25, rng_.uniform(0.9, 1.05));
    box(o, c - 0.1 * len * ax, yaw, 0.28 * len, wid / 2 - 0.1, 0.9, rng_.uniform(1.4, 1.55));
  }
  void truck(const Eigen::Vector2d& c, double yaw) {
    const int o = thing(kitti::kTruck);
    const Eigen::Vector2d ax(std::cos(yaw), std::sin(yaw));
    box(o, c + 3.0 * ax, yaw, 1.0, 1.2, 0.4, 2.9);                      // cab
    box(o, c - 1.0 * ax, yaw, 3.0, 1.25, 0.6, rng_.uniform(3.2, 3.8));  // cargo box
  }
  void person(const Eigen::Vector2d& c, double z) {
    const int o = thing(kitti::kPerson);
    const double h = rng_.uniform(1.6, 1.9);
    cylinder(o, c, rng_.uniform(0.18, 0.25), z, z + h - 0.25);
    cylinder(o, c, 0.11, z + h - 0.25, z + h);
  }
  void bicycle(const Eigen::Vector2d& c, double yaw, double z) {
    const int o = thing(kitti::kBicycle);
    box(o, c, yaw, 0.85, 0.05, z, z + 0.7);          // wheels and frame
    box(o, c, yaw, 0.45, 0.25, z + 0.85, z + 1.05);  // saddle and handlebar
  }

  // Sidewalk, street furniture, trees and buildings of one rectangular block.
  void block(const Eigen::AlignedBox2d& b) {
    const Eigen::Vector2d lo = b.min(), hi = b.max();
    const double w = hi.x() - lo.x(), h = hi.y() - lo.y();
    box(kSidewalkObj, {lo.x() + w / 2, lo.y() + kSidewalk / 2}, 0, w / 2, kSidewalk / 2, 0, kKerb);
    box(kSidewalkObj, {lo.x() + w / 2, hi.y() - kSidewalk / 2}, 0, w / 2, kSidewalk / 2, 0, kKerb);
    box(kSidewalkObj, {lo.x() + kSidewalk / 2, lo.y() + h / 2}, 0, kSidewalk / 2, h / 2 - kSidewalk,
        0, kKerb);
    box(kSidewalkObj, {hi.x() - kSidewalk / 2, lo.y() + h / 2}, 0, kSidewalk / 2, h / 2 - kSidewalk,
        0, kKerb);
    // Edges counter-clockwise: start corner, along-edge direction; inward = left of it.
    const Eigen::Vector2d corner[4] = {lo, {hi.x(), lo.y()}, hi, {lo.x(), hi.y()}};
    const double length[4] = {w, h, w, h};
    for (int e = 0; e < 4; ++e) {
      const double yaw = e * kPi / 2;
      const Eigen::Vector2d a(std::cos(yaw), std::sin(yaw)), n(-a.y(), a.x());
      edge(corner[e], a, n, yaw, length[e], std::min(w, h));
    }
  }

  void edge(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& n,
            double yaw, double len, double short_side) {
    auto at = [&](double u, double v) -> Eigen::Vector2d { return o + u * a + v * n; };
    std::vector<Eigen::Vector2d> taken;  // trees, poles and things on the sidewalk
    auto free_at = [&](const Eigen::Vector2d& p, double r) {
      for (const Eigen::Vector2d& q : taken)
        if ((p - q).norm() < r) return false;
      return true;
    };
    // Trees: on the terrain strip before the buildings when it is wide enough, else in pits at
    // the back of the sidewalk with smaller crowns.
    const double setback = rng_.uniform(2.0, 6.0);
    const double v0 = kSidewalk + setback;
    const bool strip = setback >= 3.0;
    for (double u = rng_.uniform(10, 16); u < len - 10; u += rng_.uniform(9, 15)) {
      const Eigen::Vector2d p = at(u, strip ? kSidewalk + setback / 2 : kSidewalk - 0.6);
      const double base = strip ? 0.0 : kKerb, top = base + rng_.uniform(2.4, 3.2);
      const double crown =
          strip ? std::min(setback / 2 + 0.8, rng_.uniform(1.3, 2.3)) : rng_.uniform(1.0, 1.5);
      cylinder(kTrunkObj, p, rng_.uniform(0.12, 0.2), base, top);
      cylinder(kVegObj, p, crown, top - 0.3, top + rng_.uniform(2.5, 4.5));
      taken.push_back(p);
    }
    // Poles (some with a sign facing the road) along the kerb.
    for (double u = rng_.uniform(6, 20); u < len - 6; u += rng_.uniform(18, 32)) {
      const Eigen::Vector2d p = at(u, 0.5);
      cylinder(kPoleObj, p, rng_.uniform(0.07, 0.12), kKerb, kKerb + rng_.uniform(5, 8));
      if (rng_.chance(0.4)) box(kSignObj, at(u, 0.33), yaw, 0.3, 0.02, 2.2, 2.8);
      taken.push_back(p);
    }
    // People and bicycles on the sidewalk, kept apart from each other, trees and poles.
    for (double u = rng_.uniform(4, 12); u < len - 4; u += rng_.uniform(6, 16)) {
      if (rng_.chance(0.5)) {
        const Eigen::Vector2d p = at(u, rng_.uniform(1.0, 2.0));
        if (free_at(p, 1.2)) {
          person(p, kKerb);
          taken.push_back(p);
        }
      } else if (rng_.chance(0.35)) {
        const Eigen::Vector2d p = at(u, 1.9);
        if (free_at(p, 2.0)) {
          bicycle(p, yaw, kKerb);
          taken.push_back(p);
        }
      }
    }
    // Buildings, with fences or hedges in the gaps.
    const double margin = kSidewalk + 6.0;
    const double max_depth = std::max(4.0, short_side / 2 - v0 - 1.0);
    for (double u = margin; u < len - margin - 6;) {
      const double width = std::min(rng_.uniform(10, 30), len - margin - u);
      const double depth = std::min(rng_.uniform(10, 20), max_depth);
      box(kBuildingObj, at(u + width / 2, v0 + depth / 2), yaw, width / 2, depth / 2, 0,
          rng_.uniform(6, 25));
      u += width;
      const double gap = rng_.chance(0.4) ? 0.0 : rng_.uniform(2, 9);
      if (gap > 2.5 && u + gap < len - margin) {
        if (rng_.chance(0.5))
          box(kFenceObj, at(u + gap / 2, v0 - 0.3), yaw, gap / 2 - 0.1, 0.03, 0,
              rng_.uniform(1.2, 2.0));
        else if (rng_.chance(0.5))
          box(kVegObj, at(u + gap / 2, v0 - 0.6), yaw, gap / 2 - 0.1, 0.4, 0,
              rng_.uniform(1.0, 1.6));
      }
      u += gap;
    }
  }

  // Parked cars and trucks along both sides of an axis-aligned road, away from `crossings`
  // (intervals along the road's axis).
  void parking(const Eigen::AlignedBox2d& road, bool along_x,
               const std::vector<std::pair<double, double>>& crossings) {
    const int axis = along_x ? 0 : 1;
    const double c = 0.5 * (road.min()[1 - axis] + road.max()[1 - axis]);
    for (int side = -1; side <= 1; side += 2) {
      const double lateral = c + side * (kRoadHalfWidth - 1.1);
      // Right-hand traffic: the -y side of an x road faces +x.
      const double dir = along_x ? (side < 0 ? 0.0 : kPi) : (side > 0 ? kPi / 2 : -kPi / 2);
      for (double u = road.min()[axis] + rng_.uniform(2, 8); u < road.max()[axis] - 10;) {
        const bool is_truck = rng_.chance(0.12);
        const double need = is_truck ? 9.0 : 5.0;
        bool blocked = false;
        for (const auto& [a, b] : crossings)
          if (u + need > a - 8 && u < b + 8) blocked = true;
        if (!blocked && rng_.chance(0.55)) {
          Eigen::Vector2d p;
          p[axis] = u + need / 2;
          p[1 - axis] = lateral;
          if (is_truck)
            truck(p, dir);
          else
            car(p, dir);
          u += need + rng_.uniform(0.8, 3.0);
        } else {
          u += rng_.uniform(3, 8);
        }
      }
    }
  }

  Rng& rng() { return rng_; }

 private:
  StreetScene& s_;
  Rng rng_;
  int things_ = 0;
};

void add_route(StreetScene& s, const std::vector<Eigen::Vector2d>& waypoints, double radius) {
  // Straight pieces between the crossings, quarter arcs of `radius` at each turn.
  Eigen::Vector2d at = waypoints[0];
  for (std::size_t i = 0; i + 1 < waypoints.size(); ++i) {
    const Eigen::Vector2d d = waypoints[i + 1] - waypoints[i];
    const double heading = std::atan2(d.y(), d.x());
    const double end_trim = i + 2 < waypoints.size() ? radius : 0.0;
    const double length = (waypoints[i + 1] - at).norm() - end_trim;
    s.route.push_back({at, heading, length, 0.0});
    at += length * Eigen::Vector2d(std::cos(heading), std::sin(heading));
    if (i + 2 < waypoints.size()) {
      const Eigen::Vector2d d2 = waypoints[i + 2] - waypoints[i + 1];
      const double turn = std::remainder(std::atan2(d2.y(), d2.x()) - heading, 2 * kPi);
      s.route.push_back(
          {at, heading, radius * std::abs(turn), turn > 0 ? 1 / radius : -1 / radius});
      at = waypoints[i + 1] + radius * d2.normalized();
    }
  }
}

}  // namespace

StreetScene generate_street(std::uint64_t seed, StreetSize size, int town_blocks) {
  if (town_blocks < 1 || town_blocks > 20) throw InputError("--blocks", "must be within 1..20");
  StreetScene s;
  Builder b(s, seed);
  const double w = kRoadHalfWidth;
  if (size == StreetSize::kStreet) {
    const double length = 200;
    const Eigen::AlignedBox2d road(Eigen::Vector2d(-20, -w), Eigen::Vector2d(length + 20, w));
    s.roads.push_back(road);
    b.block({Eigen::Vector2d(-20, w), Eigen::Vector2d(length + 20, w + 45)});
    b.block({Eigen::Vector2d(-20, -w - 45), Eigen::Vector2d(length + 20, -w)});
    b.parking(road, true, {});
    add_route(s, {Eigen::Vector2d(5, 0), Eigen::Vector2d(length - 5, 0)}, 8.0);
  } else {
    const int blocks = town_blocks;
    const double pitch = 90, span = blocks * pitch, outer = 45;
    for (int k = 0; k <= blocks; ++k) {
      s.roads.push_back(
          {Eigen::Vector2d(-w, k * pitch - w), Eigen::Vector2d(span + w, k * pitch + w)});
      s.roads.push_back(
          {Eigen::Vector2d(k * pitch - w, -w), Eigen::Vector2d(k * pitch + w, span + w)});
    }
    // Blocks inside the grid and a ring of blocks around it (the far side of the outer roads).
    for (int i = -1; i <= blocks; ++i)
      for (int j = -1; j <= blocks; ++j) {
        auto lo_of = [&](int k) { return k < 0 ? -w - outer : k * pitch + w; };
        auto hi_of = [&](int k) { return k >= blocks ? span + w + outer : (k + 1) * pitch - w; };
        if (i < 0 || i >= blocks || j < 0 || j >= blocks) {
          // The ring: one block beside each outer block, none at the four corners.
          if (!((i < 0 || i >= blocks) && j >= 0 && j < blocks) &&
              !((j < 0 || j >= blocks) && i >= 0 && i < blocks))
            continue;
        }
        b.block({Eigen::Vector2d(lo_of(i), lo_of(j)), Eigen::Vector2d(hi_of(i), hi_of(j))});
      }
    std::vector<std::pair<double, double>> crossings;
    for (int k = 0; k <= blocks; ++k) crossings.push_back({k * pitch - w, k * pitch + w});
    for (int k = 0; k <= blocks; ++k) {
      b.parking(s.roads[2 * k], true, crossings);
      b.parking(s.roads[2 * k + 1], false, crossings);
    }
    // Serpentine: east along y = 0, north, west along y = 90, north, ... (2 x blocks turns).
    std::vector<Eigen::Vector2d> waypoints;
    for (int k = 0; k <= blocks; ++k) {
      const double y = k * pitch;
      if (k % 2 == 0) {
        waypoints.push_back({0, y});
        waypoints.push_back({span, y});
      } else {
        waypoints.push_back({span, y});
        waypoints.push_back({0, y});
      }
    }
    add_route(s, waypoints, 8.0);
  }
  s.bounds.setEmpty();
  for (const StreetPrimitive& p : s.primitives) s.bounds.extend(p.footprint());
  for (const Eigen::AlignedBox2d& r : s.roads) s.bounds.extend(r);
  return s;
}

}  // namespace pvdb::sim
