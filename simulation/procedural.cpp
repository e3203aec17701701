#include "simulation/procedural.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>

#include "io/error.h"
#include "simulation/random.h"

namespace pvdb::sim {

SceneSize parse_scene_size(const std::string& text) {
  if (text == "room") return SceneSize::kRoom;
  if (text == "apartment") return SceneSize::kApartment;
  if (text == "floor") return SceneSize::kFloor;
  throw InputError("--size",
                   "unknown scene size '" + text + "' (expected room, apartment or floor)");
}

const char* to_string(SceneSize size) {
  switch (size) {
    case SceneSize::kRoom:
      return "room";
    case SceneSize::kApartment:
      return "apartment";
    case SceneSize::kFloor:
      return "floor";
  }
  return "?";
}

const std::vector<RawCategory>& raw_categories() {
  static const std::vector<RawCategory> table = {{1, "wall", 1},         {2, "floor", 2},
                                                 {3, "cabinet", 3},      {4, "kitchen cabinet", 3},
                                                 {5, "bed", 4},          {6, "chair", 5},
                                                 {7, "office chair", 5}, {8, "sofa", 6},
                                                 {9, "table", 7},        {10, "dining table", 7},
                                                 {11, "door", 8},        {12, "window", 9},
                                                 {13, "bookshelf", 10},  {14, "picture", 11},
                                                 {15, "counter", 12},    {16, "desk", 14},
                                                 {17, "curtain", 16},    {18, "refrigerator", 24},
                                                 {19, "toilet", 33},     {20, "sink", 34},
                                                 {21, "bathtub", 36},    {22, "ottoman", 39}};
  return table;
}

namespace {

using Box2 = Eigen::AlignedBox2d;
using Box3 = Eigen::AlignedBox3d;
using V2 = Eigen::Vector2d;
using V3 = Eigen::Vector3d;

constexpr double kWall = 0.12;         // wall thickness
constexpr double kDoorHeight = 2.1;    // top of door openings
constexpr double kOpeningWidth = 1.1;  // width of door openings between rooms

int nyu40_of(const std::string& raw) {
  for (const RawCategory& c : raw_categories()) {
    if (c.name == raw) return c.nyu40;
  }
  throw std::logic_error("simulation: unknown raw category " + raw);
}

Rgb jitter(Rgb base, Rng& rng, int amount) {
  Rgb out;
  for (int k = 0; k < 3; ++k) {
    out[k] = static_cast<std::uint8_t>(std::clamp(base[k] + rng.integer(-amount, amount), 0, 255));
  }
  return out;
}

Rgb pick(Rng& rng, std::initializer_list<Rgb> palette) {
  return jitter(palette.begin()[rng.integer(0, static_cast<int>(palette.size()) - 1)], rng, 12);
}

Rgb darker(Rgb c, double f) {
  return {static_cast<std::uint8_t>(c[0] * f), static_cast<std::uint8_t>(c[1] * f),
          static_cast<std::uint8_t>(c[2] * f)};
}

const std::initializer_list<Rgb> kWood = {
    {150, 105, 65}, {120, 80, 50}, {190, 150, 105}, {95, 65, 45}};
const std::initializer_list<Rgb> kPainted = {
    {235, 235, 230}, {60, 60, 65}, {170, 185, 200}, {200, 190, 170}};
const std::initializer_list<Rgb> kFabric = {
    {70, 90, 140}, {140, 60, 55}, {90, 120, 80}, {160, 150, 135}, {60, 60, 60}};
const std::initializer_list<Rgb> kWhite = {{240, 240, 238}, {225, 228, 232}};

enum class RoomType { kLiving, kBedroom, kKitchen, kBathroom, kOffice, kCorridor };

struct Opening {
  double a = 0, b = 0;  // interval along the side
  bool owner = false;   // this room emits the reveal faces and the floor of the passage
};

struct RoomPlan {
  Box2 interior;
  double height = 2.6;
  RoomType type = RoomType::kLiving;
  std::array<std::vector<Opening>, 4> openings;
  std::array<bool, 4> exterior{};
};

// A wall side of a rectangular room: origin + along * t runs along the wall (t in [0, length])
// with the room on the left, so local (x = along, y = inward) is a rotation about +Z by yaw.
struct Side {
  V2 origin, along, inward;
  double length = 0, yaw = 0;
};

Side side_of(const Box2& r, int s) {
  const V2 lo = r.min(), hi = r.max();
  switch (s) {
    case 0:
      return {lo, {1, 0}, {0, 1}, hi.x() - lo.x(), 0.0};
    case 1:
      return {{hi.x(), lo.y()}, {0, 1}, {-1, 0}, hi.y() - lo.y(), M_PI / 2};
    case 2:
      return {hi, {-1, 0}, {0, -1}, hi.x() - lo.x(), M_PI};
    default:
      return {{lo.x(), hi.y()}, {0, -1}, {1, 0}, hi.y() - lo.y(), -M_PI / 2};
  }
}

V3 lift(const V2& p, double z = 0) { return {p.x(), p.y(), z}; }

// Where a piece of furniture goes: local origin (back-left-bottom) and yaw, footprint w x d.
struct Placement {
  double yaw = 0;
  V2 origin;
  double w = 0, d = 0;
  Box2 footprint() const {
    const V2 a(std::cos(yaw), std::sin(yaw)), f(-std::sin(yaw), std::cos(yaw));
    Box2 box;
    for (double s : {0.0, 1.0}) {
      for (double t : {0.0, 1.0}) box.extend(origin + a * (s * w) + f * (t * d));
    }
    return box;
  }
};

Placement against_wall(const Side& side, double t, double gap, double w, double d) {
  return {side.yaw, side.origin + side.along * t + side.inward * gap, w, d};
}

// Footprint centred on c, front (local +y) facing direction theta.
Placement facing(const V2& c, double theta, double w, double d) {
  const V2 f(std::cos(theta), std::sin(theta)), a(std::sin(theta), -std::cos(theta));
  return {theta - M_PI / 2, c - a * (w / 2) - f * (d / 2), w, d};
}

// ---------------------------------------------------------------------------------------------
// Furniture, built in local coordinates: x in [0, w] along the wall, y in [0, d] towards the
// front, z up from the floor. Each function starts its own object(s).

struct Builder {
  SceneBuilder& b;
  Rng& rng;

  void place(const Placement& p) { b.set_placement(p.yaw, lift(p.origin)); }
  int begin(const std::string& raw, Rgb color) { return b.begin_object(nyu40_of(raw), raw, color); }
  void box(V3 lo, V3 hi, unsigned faces = SceneBuilder::kNoBottom) { b.add_box(lo, hi, faces); }
  void box(V3 lo, V3 hi, unsigned faces, Rgb c) { b.add_box(lo, hi, faces, c); }

  static constexpr unsigned kNoBack =
      SceneBuilder::kAllFaces & ~SceneBuilder::kMinZ & ~SceneBuilder::kMinY;

  void cabinet(const Placement& p, double h, const std::string& raw) {
    const Rgb c = pick(rng, kPainted);
    begin(raw, c);
    place(p);
    const double w = p.w, d = p.d;
    box({0, 0, 0}, {w, d - 0.02, h}, kNoBack);
    const Rgb door = jitter(c, rng, 20);
    const int doors = w > 0.7 ? 2 : 1;
    for (int i = 0; i < doors; ++i) {
      const double x0 = w * i / doors + 0.01, x1 = w * (i + 1) / doors - 0.01;
      box({x0, d - 0.02, 0.06}, {x1, d, h - 0.03}, kNoBack, door);
      const double hx = i == 0 && doors == 2 ? x1 - 0.06 : x0 + 0.03;
      box({hx, d, h * 0.6}, {hx + 0.03, d + 0.025, h * 0.6 + 0.12}, kNoBack, darker(c, 0.5));
    }
  }

  void bookshelf(const Placement& p, double h) {
    const Rgb c = pick(rng, kWood);
    begin("bookshelf", c);
    place(p);
    const double w = p.w, d = p.d, t = 0.025;
    box({0, 0, 0}, {t, d, h});
    box({w - t, 0, 0}, {w, d, h});
    box({t, 0, h - t}, {w - t, d, h});
    box({t, 0, 0}, {w - t, 0.012, h - t}, SceneBuilder::kMaxY, darker(c, 0.8));
    const int levels = rng.integer(4, 5);
    for (int k = 0; k < levels; ++k) {
      const double z = 0.04 + k * (h - 0.08) / levels;
      box({t, 0.012, z}, {w - t, d, z + t}, kNoBack);
      // Books on the shelf, as parts of the bookshelf (ScanNet has no benchmark class for them).
      double x = t + rng.uniform(0.0, 0.1);
      while (true) {
        const double bw = rng.uniform(0.12, 0.35);
        if (x + bw > w - t - 0.01) break;
        const double bh = std::min(rng.uniform(0.17, 0.27), (h - 0.08) / levels - t - 0.04);
        if (rng.chance(0.75)) {
          const double back = rng.uniform(0.02, 0.06);
          const Rgb cover = pick(
              rng, {{150, 40, 40}, {40, 70, 140}, {200, 180, 90}, {50, 110, 70}, {230, 230, 220}});
          box({x, 0.03, z + t}, {x + bw, d - back, z + t + bh}, kNoBack, cover);
        }
        x += bw + rng.uniform(0.01, 0.08);
      }
    }
  }

  void bed(const Placement& p) {
    const Rgb frame = pick(rng, kWood);
    begin("bed", frame);
    place(p);
    const double w = p.w, l = p.d;
    box({0, 0.06, 0}, {w, l, 0.3});
    box({0, 0, 0}, {w, 0.06, 1.0}, SceneBuilder::kNoBottom & ~SceneBuilder::kMinY);
    const Rgb sheet = pick(rng, kFabric);
    box({0.03, 0.08, 0.3}, {w - 0.03, l - 0.03, 0.52}, SceneBuilder::kNoBottom, pick(rng, kWhite));
    box({0.0, 0.75, 0.52}, {w, l + 0.01, 0.56}, SceneBuilder::kNoBottom, sheet);
    const int pillows = w > 1.2 ? 2 : 1;
    for (int i = 0; i < pillows; ++i) {
      const double x0 = 0.1 + i * (w - 0.2) / pillows, x1 = (i + 1) * (w - 0.2) / pillows + 0.05;
      box({x0, 0.12, 0.52}, {x1, 0.5, 0.64}, SceneBuilder::kNoBottom, pick(rng, kWhite));
    }
  }

  void chair(const Placement& p, Rgb c) {
    begin("chair", c);
    place(p);
    const double w = p.w, d = p.d, legs = 0.035, seat = 0.45;
    const Rgb leg = darker(c, 0.6);
    for (double x : {0.0, w - legs}) {
      for (double y : {0.02, d - legs})
        box({x, y, 0}, {x + legs, y + legs, seat - 0.04}, SceneBuilder::kNoBottom, leg);
    }
    box({0, 0.02, seat - 0.04}, {w, d, seat}, SceneBuilder::kAllFaces);
    box({0, 0.0, seat}, {w, 0.045, seat + rng.uniform(0.38, 0.48)}, SceneBuilder::kAllFaces);
  }

  void office_chair(const Placement& p) {
    const Rgb c = pick(rng, kFabric);
    begin("office chair", c);
    place(p);
    const double w = p.w, d = p.d;
    const Rgb metal{70, 70, 75};
    b.add_cylinder({w / 2, d / 2, 0}, 0.27, 0.05, true, false, metal);
    b.add_cylinder({w / 2, d / 2, 0.05}, 0.03, 0.36, false, false, metal);
    box({0.02, 0.05, 0.41}, {w - 0.02, d, 0.48}, SceneBuilder::kAllFaces);
    box({0.04, 0.0, 0.55}, {w - 0.04, 0.06, 1.0}, SceneBuilder::kAllFaces);
    box({w / 2 - 0.03, 0.02, 0.48}, {w / 2 + 0.03, 0.05, 0.55}, SceneBuilder::kAllFaces, metal);
  }

  void sofa(const Placement& p) {
    const Rgb c = pick(rng, kFabric);
    begin("sofa", c);
    place(p);
    const double w = p.w, d = p.d, arm = 0.18;
    box({0, 0, 0.05}, {w, d, 0.42}, SceneBuilder::kAllFaces & ~SceneBuilder::kMinY);
    box({0, 0, 0.42}, {w, 0.22, 0.85},
        SceneBuilder::kAllFaces & ~SceneBuilder::kMinY & ~SceneBuilder::kMinZ);
    box({0, 0.22, 0.42}, {arm, d, 0.63}, SceneBuilder::kNoBottom);
    box({w - arm, 0.22, 0.42}, {w, d, 0.63}, SceneBuilder::kNoBottom);
    const int cushions = w > 1.8 ? 3 : 2;
    const Rgb cc = jitter(c, rng, 18);
    for (int i = 0; i < cushions; ++i) {
      const double span = (w - 2 * arm) / cushions;
      box({arm + i * span + 0.01, 0.24, 0.42}, {arm + (i + 1) * span - 0.01, d - 0.02, 0.52},
          SceneBuilder::kNoBottom, cc);
    }
    for (double x : {0.04, w - 0.08}) {
      for (double y : {0.04, d - 0.08})
        box({x, y, 0}, {x + 0.04, y + 0.04, 0.05}, SceneBuilder::kNoBottom, darker(c, 0.4));
    }
  }

  void table(const Placement& p, double h, const std::string& raw) {
    const Rgb c = pick(rng, kWood);
    begin(raw, c);
    place(p);
    const double w = p.w, d = p.d, leg = 0.05, inset = 0.05;
    box({0, 0, h - 0.04}, {w, d, h}, SceneBuilder::kAllFaces);
    for (double x : {inset, w - inset - leg}) {
      for (double y : {inset, d - inset - leg}) box({x, y, 0}, {x + leg, y + leg, h - 0.04});
    }
  }

  void desk(const Placement& p) {
    const Rgb c = pick(rng, kWood);
    begin("desk", c);
    place(p);
    const double w = p.w, d = p.d;
    box({0, 0, 0.71}, {w, d, 0.74}, SceneBuilder::kAllFaces & ~SceneBuilder::kMinY);
    box({0.02, 0, 0}, {0.05, d - 0.03, 0.71}, kNoBack);
    const Rgb drawers = jitter(c, rng, 15);
    box({w - 0.43, 0, 0}, {w - 0.02, d - 0.03, 0.71}, kNoBack, drawers);
    for (int k = 0; k < 3; ++k) {
      const double z = 0.05 + k * 0.22;
      box({w - 0.40, d - 0.03, z}, {w - 0.05, d - 0.01, z + 0.18}, kNoBack,
          jitter(drawers, rng, 10));
    }
  }

  void counter_with_sink(const Placement& p) {
    const Rgb c = pick(rng, kPainted);
    begin("counter", c);
    place(p);
    const double w = p.w, d = p.d, h = 0.9;
    box({0, 0, 0.1}, {w, d - 0.05, h - 0.04}, kNoBack);
    box({0, 0, 0}, {w, d - 0.1, 0.1}, kNoBack, darker(c, 0.5));
    box({0, 0, h - 0.04}, {w, d, h}, SceneBuilder::kAllFaces & ~SceneBuilder::kMinY,
        pick(rng, {{90, 90, 90}, {200, 195, 185}}));
    const Rgb steel{185, 188, 192};
    begin("sink", steel);
    const double x0 = rng.uniform(0.2, std::max(0.2, w - 0.8));
    box({x0, 0.1, h}, {x0 + 0.6, 0.5, h + 0.1}, SceneBuilder::kNoBottom);
    b.add_cylinder({x0 + 0.3, 0.05, h}, 0.02, 0.28, true, false, steel);
    box({x0 + 0.28, 0.05, h + 0.26}, {x0 + 0.32, 0.2, h + 0.29}, SceneBuilder::kAllFaces, steel);
  }

  void refrigerator(const Placement& p) {
    const Rgb c = pick(rng, {{235, 235, 235}, {180, 182, 185}});
    begin("refrigerator", c);
    place(p);
    const double w = p.w, d = p.d, h = rng.uniform(1.75, 1.9);
    box({0, 0, 0}, {w, d - 0.04, h}, kNoBack);
    box({0.01, d - 0.04, 0.05}, {w - 0.01, d, 1.15}, kNoBack);
    box({0.01, d - 0.04, 1.17}, {w - 0.01, d, h - 0.02}, kNoBack);
    const Rgb handle = darker(c, 0.5);
    box({w - 0.09, d, 0.8}, {w - 0.06, d + 0.04, 1.1}, kNoBack, handle);
    box({w - 0.09, d, 1.22}, {w - 0.06, d + 0.04, 1.45}, kNoBack, handle);
  }

  void toilet(const Placement& p) {
    const Rgb c = pick(rng, kWhite);
    begin("toilet", c);
    place(p);
    const double w = p.w;
    box({w / 2 - 0.2, 0, 0.38}, {w / 2 + 0.2, 0.19, 0.78}, kNoBack);
    box({w / 2 - 0.21, 0.0, 0.78}, {w / 2 + 0.21, 0.2, 0.8},
        SceneBuilder::kAllFaces & ~SceneBuilder::kMinY);
    b.add_cylinder({w / 2, 0.4, 0}, 0.13, 0.3, false, false, c);
    b.add_cylinder({w / 2, 0.42, 0.3}, 0.2, 0.1, true, true, c);
    b.add_cylinder({w / 2, 0.42, 0.4}, 0.2, 0.02, true, false, jitter(c, rng, 15));
  }

  void pedestal_sink(const Placement& p) {
    const Rgb c = pick(rng, kWhite);
    begin("sink", c);
    place(p);
    const double w = p.w, d = p.d;
    b.add_cylinder({w / 2, 0.2, 0}, 0.09, 0.76, false, false, c);
    box({0, 0, 0.76}, {w, d, 0.9}, SceneBuilder::kAllFaces & ~SceneBuilder::kMinY);
    b.add_cylinder({w / 2, 0.05, 0.9}, 0.015, 0.16, true, false, {185, 188, 192});
  }

  void bathtub(const Placement& p) {
    const Rgb c = pick(rng, kWhite);
    begin("bathtub", c);
    place(p);
    const double w = p.w, d = p.d, h = 0.55, t = 0.08;
    box({0, d - t, 0}, {w, d, h});
    box({0, 0, 0}, {w, t, h}, kNoBack);
    box({0, t, 0}, {t, d - t, h});
    box({w - t, t, 0}, {w, d - t, h});
    box({t, t, 0}, {w - t, d - t, 0.12}, SceneBuilder::kMaxZ);
  }

  void ottoman(const Placement& p) {
    const Rgb c = pick(rng, kFabric);
    begin("ottoman", c);
    place(p);
    box({0, 0, 0}, {p.w, p.d, 0.36});
    box({0.02, 0.02, 0.36}, {p.w - 0.02, p.d - 0.02, 0.42}, SceneBuilder::kNoBottom,
        jitter(c, rng, 20));
  }

  // Wall-mounted pieces: local y = 0 is the wall plane.
  void door(const Placement& p) {
    const Rgb c = pick(rng, {{245, 245, 240}, {150, 105, 65}, {110, 75, 50}});
    begin("door", c);
    place(p);
    const double w = p.w;
    box({0, 0, 0}, {w, 0.04, 2.05}, kNoBack);
    const Rgb metal{190, 190, 195};
    box({w - 0.14, 0.04, 1.0}, {w - 0.04, 0.09, 1.03}, kNoBack, metal);
  }

  void window(const Placement& p, double sill, double top) {
    const Rgb frame = pick(rng, kWhite);
    begin("window", frame);
    place(p);
    const double w = p.w, f = 0.05, depth = 0.06;
    box({0, 0, sill}, {w, depth + 0.06, sill + f}, kNoBack);
    box({0, 0, top - f}, {w, depth, top}, kNoBack);
    box({0, 0, sill + f}, {f, depth, top - f}, kNoBack);
    box({w - f, 0, sill + f}, {w, depth, top - f}, kNoBack);
    if (w > 1.1) box({w / 2 - f / 2, 0, sill + f}, {w / 2 + f / 2, depth, top - f}, kNoBack);
    box({f, 0, sill + f}, {w - f, 0.015, top - f}, SceneBuilder::kMaxY, {165, 200, 225});
  }

  void picture(const Placement& p, double z0, double z1) {
    const Rgb frame = pick(rng, {{40, 40, 40}, {150, 110, 60}, {230, 230, 230}});
    begin("picture", frame);
    place(p);
    const double w = p.w, f = 0.03, depth = 0.03;
    box({0, 0, z0}, {w, depth, z0 + f}, kNoBack);
    box({0, 0, z1 - f}, {w, depth, z1}, kNoBack);
    box({0, 0, z0 + f}, {f, depth, z1 - f}, kNoBack);
    box({w - f, 0, z0 + f}, {w, depth, z1 - f}, kNoBack);
    const int bands = rng.integer(2, 4);
    for (int i = 0; i < bands; ++i) {
      const double x0 = f + (w - 2 * f) * i / bands, x1 = f + (w - 2 * f) * (i + 1) / bands;
      box({x0, 0, z0 + f}, {x1, 0.015, z1 - f}, SceneBuilder::kMaxY,
          pick(rng,
               {{200, 80, 60}, {60, 120, 180}, {230, 200, 90}, {80, 150, 90}, {240, 230, 210}}));
    }
  }

  void curtain(const Placement& p, double top) {
    const Rgb c = pick(rng, kFabric);
    begin("curtain", c);
    place(p);
    const int folds = 5;
    for (int i = 0; i < folds; ++i) {
      const double x0 = p.w * i / folds, x1 = p.w * (i + 1) / folds;
      box({x0, 0.02, 0.05}, {x1, i % 2 ? 0.06 : 0.09, top},
          SceneBuilder::kAllFaces & ~SceneBuilder::kMinY, i % 2 ? darker(c, 0.85) : c);
    }
  }
};

// ---------------------------------------------------------------------------------------------
// Furnishing one room: pieces are placed by rejection sampling against the boxes already taken
// (furniture volumes, clearance in front of doors and openings, the space in front of windows).

class Furnisher {
 public:
  Furnisher(Builder& build, Rng& rng, const RoomPlan& room) : f_(build), rng_(rng), room_(room) {
    for (int s = 0; s < 4; ++s) {
      const Side side = side_of(room.interior, s);
      for (const Opening& o : room.openings[s]) {
        take(against_wall(side, o.a - 0.1, 0, o.b - o.a + 0.2, 1.0).footprint(), 0, kDoorHeight);
      }
    }
  }

  // Every random draw is its own statement: the order of evaluation of function arguments is
  // unspecified in C++, and the scene must not depend on the compiler.
  void furnish() {
    const double area = room_.interior.volume();
    switch (room_.type) {
      case RoomType::kLiving: {
        doors(1);
        windows(rng_.integer(1, 2), true);
        dining_group(rng_.integer(3, 4));
        const double sofa_w = rng_.uniform(1.6, 2.2);
        const double sofa_d = rng_.uniform(0.85, 0.95);
        wall_piece([&](const Placement& p) { f_.sofa(p); }, sofa_w, sofa_d, 0.85);
        const int shelves = rng_.integer(1, 2);
        const double shelf_w = rng_.uniform(0.8, 1.0);
        const double shelf_h = rng_.uniform(1.8, 2.0);
        wall_row([&](const Placement& p) { f_.bookshelf(p, shelf_h); }, shelves, shelf_w, 0.33,
                 shelf_h);
        const double cab_w = rng_.uniform(0.8, 1.2);
        const double cab_h = rng_.uniform(0.75, 0.95);
        wall_piece([&](const Placement& p) { f_.cabinet(p, cab_h, "cabinet"); }, cab_w, 0.45,
                   cab_h);
        if (rng_.chance(0.5))
          free_piece([&](const Placement& p) { f_.ottoman(p); }, 0.5, 0.5, 0.42);
        pictures(rng_.integer(1, 2));
        break;
      }
      case RoomType::kBedroom: {
        doors(1);
        windows(1, true);
        const double bed_w = rng_.chance(0.6) ? rng_.uniform(1.4, 1.8) : 0.95;
        const double bed_l = rng_.uniform(2.0, 2.1);
        wall_piece([&](const Placement& p) { f_.bed(p); }, bed_w, bed_l, 1.0);
        const double cab_h = rng_.uniform(0.55, 0.7);
        wall_row([&](const Placement& p) { f_.cabinet(p, cab_h, "cabinet"); }, 2, 0.5, 0.45, cab_h);
        desk_row(1);
        if (area > 14)
          wall_piece([&](const Placement& p) { f_.bookshelf(p, 1.9); }, 0.8, 0.33, 1.9);
        pictures(1);
        break;
      }
      case RoomType::kKitchen: {
        doors(area > 12 ? 1 : 0);
        windows(1, false);
        const double counter_w = rng_.uniform(1.6, 2.4);
        wall_piece([&](const Placement& p) { f_.counter_with_sink(p); }, counter_w, 0.62, 0.9);
        wall_piece([&](const Placement& p) { f_.refrigerator(p); }, 0.7, 0.7, 1.9);
        wall_row([&](const Placement& p) { f_.cabinet(p, 0.9, "kitchen cabinet"); }, 2, 0.6, 0.6,
                 0.9);
        dining_group(rng_.integer(2, 4));
        break;
      }
      case RoomType::kBathroom: {
        doors(0);
        windows(rng_.integer(0, 1), false);
        const double tub_w = rng_.uniform(1.6, 1.75);
        wall_piece([&](const Placement& p) { f_.bathtub(p); }, tub_w, 0.75, 0.55);
        wall_piece([&](const Placement& p) { f_.toilet(p); }, 0.5, 0.7, 0.8);
        wall_piece([&](const Placement& p) { f_.pedestal_sink(p); }, 0.55, 0.45, 1.06);
        wall_piece([&](const Placement& p) { f_.cabinet(p, 0.85, "cabinet"); }, 0.6, 0.4, 0.85);
        pictures(rng_.integer(0, 1));
        break;
      }
      case RoomType::kOffice: {
        doors(rng_.integer(0, 1));
        windows(rng_.integer(1, 2), false);
        desk_row(rng_.integer(2, 3));
        const double shelf_w = rng_.uniform(0.8, 1.0);
        const double shelf_h = rng_.uniform(1.8, 2.0);
        wall_row([&](const Placement& p) { f_.bookshelf(p, shelf_h); }, 2, shelf_w, 0.33, shelf_h);
        const int cabinets = rng_.integer(1, 3);
        wall_row([&](const Placement& p) { f_.cabinet(p, 0.75, "cabinet"); }, cabinets, 0.5, 0.45,
                 0.75);
        if (area > 18) dining_group(4);
        pictures(1);
        break;
      }
      case RoomType::kCorridor: {
        windows(1, false);
        pictures(rng_.integer(2, 4));
        const int cabinets = rng_.integer(1, 2);
        wall_row([&](const Placement& p) { f_.cabinet(p, 0.8, "cabinet"); }, cabinets, 0.8, 0.4,
                 0.8);
        doors(rng_.integer(0, 2));
        break;
      }
    }
  }

 private:
  bool fits(const Box2& fp, double z0, double z1, double margin) const {
    const Box2 inside(room_.interior.min().array() - 1e-9, room_.interior.max().array() + 1e-9);
    if (!inside.contains(fp)) return false;
    const Box3 box(V3(fp.min().x() + margin, fp.min().y() + margin, z0),
                   V3(fp.max().x() - margin, fp.max().y() - margin, z1));
    for (const Box3& t : taken_) {
      if (!box.intersection(t).isEmpty() && (box.intersection(t).sizes().array() > 1e-9).all())
        return false;
    }
    return true;
  }
  void take(const Box2& fp, double z0, double z1) {
    taken_.emplace_back(lift(fp.min(), z0), lift(fp.max(), z1));
  }

  // Tries random positions along random walls for a footprint w x d of height h.
  bool wall_spot(double w, double d, double h, double gap, Placement& out) {
    for (int attempt = 0; attempt < 60; ++attempt) {
      const int s = rng_.integer(0, 3);
      const Side side = side_of(room_.interior, s);
      if (side.length < w + 0.1) continue;
      const Placement p = against_wall(side, rng_.uniform(0.05, side.length - w - 0.05), gap, w, d);
      if (fits(p.footprint(), 0, h, -0.02)) {
        out = p;
        return true;
      }
    }
    return false;
  }

  void wall_piece(const std::function<void(const Placement&)>& build, double w, double d,
                  double h) {
    wall_row(build, 1, w, d, h);
  }

  // `count` equal pieces side by side along one wall (the hard case for association).
  void wall_row(const std::function<void(const Placement&)>& build, int count, double w, double d,
                double h) {
    const double gap = 0.02;
    Placement row;
    if (!wall_spot(count * w + (count - 1) * gap, d, h, 0.02, row)) return;
    take(row.footprint(), 0, h);
    const V2 along(std::cos(row.yaw), std::sin(row.yaw));
    for (int i = 0; i < count; ++i) build({row.yaw, row.origin + along * (i * (w + gap)), w, d});
  }

  // Desks side by side along a wall, an office chair in front of each.
  void desk_row(int count) {
    const double w = rng_.uniform(1.2, 1.5), d = rng_.uniform(0.65, 0.75), gap = 0.02;
    Placement row;
    if (!wall_spot(count * w + (count - 1) * gap, d + 0.55, 1.0, 0.02, row)) return;
    take(row.footprint(), 0, 1.0);
    const V2 along(std::cos(row.yaw), std::sin(row.yaw)),
        front(-std::sin(row.yaw), std::cos(row.yaw));
    for (int i = 0; i < count; ++i) {
      const V2 o = row.origin + along * (i * (w + gap));
      f_.desk({row.yaw, o, w, d});
      const double offset = rng_.uniform(0.3, 0.45);
      const double pull = rng_.uniform(-0.05, 0.05);
      const V2 chair = o + along * (w * offset) + front * (d + 0.28 + pull);
      f_.office_chair(facing(chair, row.yaw - M_PI / 2, 0.52, 0.52));
    }
  }

  void free_piece(const std::function<void(const Placement&)>& build, double w, double d,
                  double h) {
    for (int attempt = 0; attempt < 40; ++attempt) {
      const double x = rng_.uniform(room_.interior.min().x() + 0.5, room_.interior.max().x() - 0.5);
      const double y = rng_.uniform(room_.interior.min().y() + 0.5, room_.interior.max().y() - 0.5);
      const V2 c(x, y);
      const Placement p = facing(c, rng_.integer(0, 3) * M_PI / 2, w, d);
      if (fits(p.footprint(), 0, h, -0.3)) {
        take(p.footprint(), 0, h);
        build(p);
        return;
      }
    }
  }

  // A table with chairs on its long sides facing it, all chairs alike (same model and colour).
  void dining_group(int chairs) {
    const double tw = chairs > 2 ? rng_.uniform(1.3, 1.7) : rng_.uniform(0.9, 1.1);
    const double td = rng_.uniform(0.8, 0.95), cw = rng_.uniform(0.42, 0.48), cd = cw + 0.03;
    const bool along_x = rng_.chance(0.5);
    const Box2& r = room_.interior;
    for (int attempt = 0; attempt < 60; ++attempt) {
      const double x = rng_.uniform(r.min().x() + 1.0, r.max().x() - 1.0);
      const double y = rng_.uniform(r.min().y() + 1.0, r.max().y() - 1.0);
      const V2 c(x, y);
      const double theta = along_x ? M_PI / 2 : 0.0;  // table front direction (local +y)
      const Placement t = facing(c, theta, tw, td);
      const Placement group = facing(c, theta, tw + 0.1, td + 2 * cd + 0.2);
      if (!fits(group.footprint(), 0, 1.0, -0.35)) continue;
      take(group.footprint(), 0, 1.0);
      f_.table(t, 0.74, "dining table");
      const V2 front(std::cos(theta), std::sin(theta)), across(std::sin(theta), -std::cos(theta));
      const Rgb chair_color = pick(rng_, kWood);
      const int per_side[2] = {(chairs + 1) / 2, chairs / 2};
      for (int side = 0; side < 2; ++side) {
        const double sign = side == 0 ? 1 : -1;
        for (int i = 0; i < per_side[side]; ++i) {
          const double u = (i + 0.5) / per_side[side] - 0.5;
          const V2 pos = c + across * (u * tw) + front * (sign * (td / 2 + cd / 2 - 0.05));
          f_.chair(facing(pos, theta + (side == 0 ? M_PI : 0.0), cw, cd),
                   jitter(chair_color, rng_, 4));
        }
      }
      return;
    }
  }

  void doors(int count) {
    for (int i = 0; i < count; ++i) {
      Placement p;
      const double w = rng_.uniform(0.85, 0.95);
      if (!wall_spot(w, 1.0, kDoorHeight, 0.0, p)) return;
      take(p.footprint(), 0, kDoorHeight);
      p.d = 0.09;
      f_.door(p);
    }
  }

  void windows(int count, bool curtains) {
    for (int i = 0; i < count; ++i) {
      const double w = rng_.uniform(0.9, 1.6), sill = rng_.uniform(0.85, 0.95),
                   top = std::min(sill + rng_.uniform(1.1, 1.3), room_.height - 0.2);
      const double span = curtains ? w + 0.8 : w;
      for (int attempt = 0; attempt < 60; ++attempt) {
        const int s = rng_.integer(0, 3);
        if (!room_.exterior[s]) continue;
        const Side side = side_of(room_.interior, s);
        if (side.length < span + 0.2) continue;
        const double t = rng_.uniform(0.1, side.length - span - 0.1);
        const Placement zone = against_wall(side, t, 0, span, 0.6);
        if (!fits(zone.footprint(), sill - 0.05, room_.height, 0)) continue;
        take(zone.footprint(), sill - 0.05, room_.height);
        take(against_wall(side, t, 0, span, 0.12).footprint(), 0, room_.height);
        const double x = curtains ? t + 0.4 : t;
        f_.window(against_wall(side, x, 0, w, 0.12), sill, top);
        if (curtains) {
          f_.curtain(against_wall(side, t, 0, 0.38, 0.09), room_.height - 0.1);
          f_.curtain(against_wall(side, t + w + 0.42, 0, 0.38, 0.09), room_.height - 0.1);
        }
        break;
      }
    }
  }

  void pictures(int count) {
    for (int i = 0; i < count; ++i) {
      const double w = rng_.uniform(0.4, 1.0), h = rng_.uniform(0.3, 0.7),
                   zc = rng_.uniform(1.45, 1.65);
      Placement p;
      if (!wall_spot(w, 0.15, 1.0, 0.0, p)) continue;
      // wall_spot tested the floor-to-1 m volume; a picture needs its own height band free.
      if (!fits(p.footprint(), zc - h / 2 - 0.05, zc + h / 2 + 0.05, -0.02)) continue;
      take(p.footprint(), zc - h / 2 - 0.05, zc + h / 2 + 0.05);
      p.d = 0.03;
      f_.picture(p, zc - h / 2, zc + h / 2);
    }
  }

  Builder& f_;
  Rng& rng_;
  const RoomPlan& room_;
  std::vector<Box3> taken_;
};

// Walls (one object per side, inward faces, cut around openings) and the floor of a room.
void build_shell(SceneBuilder& b, Rng& rng, const RoomPlan& room) {
  b.set_placement(0, V3::Zero());
  const Rgb wall_color =
      pick(rng, {{230, 225, 215}, {215, 220, 225}, {225, 215, 195}, {200, 210, 195}});
  const V3 up(0, 0, 1);
  const double H = room.height;
  for (int s = 0; s < 4; ++s) {
    const Side side = side_of(room.interior, s);
    const V3 along = lift(side.along), inward = lift(side.inward);
    b.begin_object(1, "wall", wall_color);
    auto piece = [&](double t0, double t1, double z0, double z1) {
      if (t1 - t0 > 1e-6)
        b.add_quad(lift(side.origin, z0) + along * t0, up * (z1 - z0), along * (t1 - t0),
                   wall_color);
    };
    std::vector<Opening> openings = room.openings[s];
    std::sort(openings.begin(), openings.end(),
              [](const Opening& x, const Opening& y) { return x.a < y.a; });
    double t = 0;
    for (const Opening& o : openings) {
      piece(t, o.a, 0, H);
      piece(o.a, o.b, kDoorHeight, H);
      t = o.b;
      if (o.owner) {
        const V3 base = lift(side.origin) + along * o.a;
        const V3 out = -inward * kWall;
        b.add_quad(base, up * kDoorHeight, out, wall_color);
        b.add_quad(base + along * (o.b - o.a), out, up * kDoorHeight, wall_color);
        b.add_quad(base + up * kDoorHeight, along * (o.b - o.a), out, wall_color);
      }
    }
    piece(t, side.length, 0, H);
  }
  const Rgb floor_color =
      pick(rng, {{160, 120, 85}, {120, 120, 125}, {190, 180, 165}, {140, 100, 70}});
  b.begin_object(2, "floor", floor_color);
  const V2 lo = room.interior.min(), size = room.interior.sizes();
  b.add_quad(lift(lo), V3(size.x(), 0, 0), V3(0, size.y(), 0), floor_color);
  for (int s = 0; s < 4; ++s) {
    const Side side = side_of(room.interior, s);
    for (const Opening& o : room.openings[s]) {
      if (o.owner)
        b.add_quad(lift(side.origin) + lift(side.along) * o.a, -lift(side.inward) * kWall,
                   lift(side.along) * (o.b - o.a), floor_color);
    }
  }
}

// Adds an opening between two rooms that share the wall between sides sa (of a) and sb (of b).
void connect(RoomPlan& a, int sa, RoomPlan& b, int sb, Rng& rng) {
  const Side side_a = side_of(a.interior, sa), side_b = side_of(b.interior, sb);
  // The shared stretch, in world coordinates along the wall direction of a.
  const V2 a0 = side_a.origin, a1 = side_a.origin + side_a.along * side_a.length;
  const V2 b0 = side_b.origin, b1 = side_b.origin + side_b.along * side_b.length;
  const int axis = std::abs(side_a.along.x()) > 0.5 ? 0 : 1;
  const double lo = std::max(std::min(a0[axis], a1[axis]), std::min(b0[axis], b1[axis]));
  const double hi = std::min(std::max(a0[axis], a1[axis]), std::max(b0[axis], b1[axis]));
  const double c = rng.uniform(lo + 0.3 + kOpeningWidth / 2, hi - 0.3 - kOpeningWidth / 2);
  auto to_t = [&](const Side& s, double w) { return (w - s.origin[axis]) / s.along[axis]; };
  auto add = [&](RoomPlan& r, const Side& s, int side, bool owner) {
    const double t0 = to_t(s, c - kOpeningWidth / 2), t1 = to_t(s, c + kOpeningWidth / 2);
    r.openings[side].push_back({std::min(t0, t1), std::max(t0, t1), owner});
  };
  add(a, side_a, sa, true);
  add(b, side_b, sb, false);
}

std::vector<RoomPlan> plan_room(Rng& rng) {
  RoomPlan room;
  const double width = rng.uniform(4.6, 5.4);
  const double depth = rng.uniform(3.6, 4.4);
  room.interior = Box2(V2(0, 0), V2(width, depth));
  room.height = rng.uniform(2.5, 2.7);
  room.type = RoomType::kLiving;
  room.exterior = {true, true, true, true};
  return {room};
}

// A 2 x 2 grid of rooms (living room, bedroom, kitchen, bathroom) joined along a spanning tree.
std::vector<RoomPlan> plan_apartment(Rng& rng) {
  const double widths[2] = {rng.uniform(4.2, 5.2), rng.uniform(3.0, 4.0)};
  const double depths[2] = {rng.uniform(4.0, 4.8), rng.uniform(3.0, 3.8)};
  const double height = rng.uniform(2.5, 2.7);
  std::vector<RoomPlan> rooms(4);
  const RoomType types[4] = {RoomType::kLiving, RoomType::kKitchen, RoomType::kBedroom,
                             RoomType::kBathroom};
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 2; ++i) {
      RoomPlan& r = rooms[j * 2 + i];
      const double x0 = i == 0 ? 0 : widths[0] + kWall, y0 = j == 0 ? 0 : depths[0] + kWall;
      r.interior = Box2(V2(x0, y0), V2(x0 + widths[i], y0 + depths[j]));
      r.height = height;
      r.type = types[j * 2 + i];
      r.exterior = {j == 0, i == 1, j == 1, i == 0};
    }
  }
  // The living room (0) opens to the kitchen (1) and the bedroom (2); the bathroom (3) opens to
  // the bedroom or the kitchen.
  connect(rooms[0], 1, rooms[1], 3, rng);
  connect(rooms[0], 2, rooms[2], 0, rng);
  if (rng.chance(0.5)) {
    connect(rooms[2], 1, rooms[3], 3, rng);
  } else {
    connect(rooms[1], 2, rooms[3], 0, rng);
  }
  return rooms;
}

// A corridor along x with a row of rooms on each side, each room opening onto the corridor.
// Tour order: the corridor first, then the rooms from west to east alternating sides.
std::vector<RoomPlan> plan_floor(Rng& rng) {
  const int per_side = rng.integer(6, 7);
  const double corridor_w = rng.uniform(1.9, 2.2), height = rng.uniform(2.6, 2.8);
  std::vector<double> south, north;
  double length = 0;
  for (int i = 0; i < per_side; ++i) south.push_back(rng.uniform(3.6, 5.4)), length += south.back();
  length += (per_side - 1) * kWall;
  double acc = 0;
  for (int i = 0; i < per_side - 1; ++i)
    north.push_back(rng.uniform(3.6, 5.4)), acc += north.back() + kWall;
  north.push_back(length - acc);
  if (north.back() < 2.8) {  // rebalance: shrink the other north rooms evenly
    const double deficit = 2.8 - north.back();
    for (int i = 0; i < per_side - 1; ++i) north[i] -= deficit / (per_side - 1);
    north.back() = 2.8;
  }
  const double depth_s = rng.uniform(4.2, 5.4), depth_n = rng.uniform(4.2, 5.4);
  std::vector<RoomPlan> rooms;
  RoomPlan corridor;
  corridor.interior = Box2(V2(0, 0), V2(length, corridor_w));
  corridor.height = height;
  corridor.type = RoomType::kCorridor;
  corridor.exterior = {false, true, false, true};
  rooms.push_back(corridor);
  const RoomType kinds[] = {RoomType::kOffice,   RoomType::kOffice,  RoomType::kLiving,
                            RoomType::kBathroom, RoomType::kKitchen, RoomType::kBedroom,
                            RoomType::kOffice};
  std::vector<RoomPlan> side_rooms[2];
  for (int row = 0; row < 2; ++row) {
    const std::vector<double>& widths = row == 0 ? south : north;
    double x = 0;
    for (int i = 0; i < per_side; ++i) {
      RoomPlan r;
      const double y0 = row == 0 ? -kWall - depth_s : corridor_w + kWall;
      const double y1 = row == 0 ? -kWall : corridor_w + kWall + depth_n;
      r.interior = Box2(V2(x, y0), V2(x + widths[i], y1));
      r.height = height;
      r.type = kinds[rng.integer(0, 6)];
      r.exterior = {row == 0, i == per_side - 1, row == 1, i == 0};
      side_rooms[row].push_back(r);
      x += widths[i] + kWall;
    }
  }
  for (int i = 0; i < per_side; ++i) {
    for (int row = 0; row < 2; ++row) {
      RoomPlan& r = side_rooms[row][i];
      connect(r, row == 0 ? 2 : 0, rooms[0], row == 0 ? 0 : 2, rng);
      rooms.push_back(r);
    }
  }
  return rooms;
}

}  // namespace

Scene generate_scene(std::uint64_t seed, SceneSize size, const std::string& name) {
  Rng rng(stream_seed(seed, 1));
  std::vector<RoomPlan> rooms = size == SceneSize::kRoom        ? plan_room(rng)
                                : size == SceneSize::kApartment ? plan_apartment(rng)
                                                                : plan_floor(rng);
  Scene scene;
  scene.name = name;
  scene.label_table = raw_categories();
  SceneBuilder builder(scene);
  Builder furniture{builder, rng};
  for (const RoomPlan& room : rooms) {
    build_shell(builder, rng, room);
    Furnisher(furniture, rng, room).furnish();
    scene.rooms.push_back(room.interior);
  }
  return scene;
}

}  // namespace pvdb::sim
