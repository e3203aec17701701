#pragma once
// Procedural streets for the LiDAR simulator, made of exact primitives (yawed boxes, vertical
// cylinders, the ground plane z = 0) at real sizes, each belonging to one object labelled with a
// SemanticKITTI raw class id: road, sidewalk (0.15 m kerbs), terrain, building, fence,
// vegetation (hedges, tree crowns), trunk, pole, traffic-sign (stuff) and car, truck, bicycle,
// person (things, instance ids 1, 2, ... stable per object). The ground plane is road inside
// the road rectangles and terrain elsewhere. World frame: metres, +Z up, road at z = 0.
//  - street: one straight road of 200 m between two rows of buildings (a test runs it in seconds);
//  - town: a grid of 3 x 3 blocks of 90 m (4 x 4 crossings), a serpentine route of about 1.3 km
//    with six turns; `town_blocks` = N makes it N x N blocks (a route of (N + 1) rows of 90 N m
//    and 2 N turns: 6 blocks give 4.28 km).
// The car's route runs along the right lane (1.75 m right of the centre line) with quarter-circle
// turns of 8 m radius at the crossings. The same (seed, size) gives the same street everywhere.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace pvdb::sim {

// SemanticKITTI raw ids (semantic-kitti.yaml) the generator uses.
namespace kitti {
constexpr int kCar = 10, kBicycle = 11, kMotorcycle = 15, kTruck = 18, kPerson = 30,
              kBicyclist = 31, kRoad = 40, kSidewalk = 48, kBuilding = 50, kFence = 51,
              kVegetation = 70, kTrunk = 71, kTerrain = 72, kPole = 80, kTrafficSign = 81;
bool is_thing(int raw_id);
}  // namespace kitti

enum class StreetSize { kStreet, kTown };

// "street" | "town"; anything else throws InputError naming --size.
StreetSize parse_street_size(const std::string& text);

struct StreetObject {
  int semantic = 0;  // SemanticKITTI raw id
  int instance = 0;  // things: 1, 2, ...; stuff: 0
};

// A box of half extents (hx, hy) about (cx, cy), turned by `yaw` about +Z, between z0 and z1; or
// a vertical cylinder of radius `radius` about (cx, cy) between z0 and z1.
struct StreetPrimitive {
  enum Kind { kBox, kCylinder } kind = kBox;
  double cx = 0, cy = 0, yaw = 0, hx = 0, hy = 0, radius = 0, z0 = 0, z1 = 0;
  int object = 0;
  Eigen::AlignedBox2d footprint() const;  // xy bounds
};

// One piece of the route: a straight segment or a circular arc.
struct RoutePiece {
  Eigen::Vector2d start;
  double heading = 0;    // radians, at the start
  double length = 0;     // metres along the route
  double curvature = 0;  // 1/radius, + = left turn, 0 = straight
};

struct StreetScene {
  std::vector<StreetObject> objects;  // objects[0] = road, objects[1] = terrain (the ground)
  std::vector<StreetPrimitive> primitives;
  std::vector<Eigen::AlignedBox2d> roads;  // ground inside is road, outside terrain
  std::vector<RoutePiece> route;
  Eigen::AlignedBox2d bounds;  // of everything

  double route_length() const;
  // Position and heading at distance s along the route (clamped to its ends).
  void route_at(double s, Eigen::Vector2d& position, double& heading) const;
};

constexpr int kGroundRoad = 0, kGroundTerrain = 1;

constexpr int kDefaultTownBlocks = 3;

// `town_blocks` (1..20) applies to the town only.
StreetScene generate_street(std::uint64_t seed, StreetSize size,
                            int town_blocks = kDefaultTownBlocks);

}  // namespace pvdb::sim
