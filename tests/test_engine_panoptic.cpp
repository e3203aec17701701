// Multi-frame panoptic mapping through the Mapper on analytic scenes with exact depth: instance ids
// across frames (2D ids that change or swap, objects leaving and returning, new objects), stuff
// ids, greedy vs Hungarian association, thresholds, and determinism over thread counts.
#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "engine/mapper.h"
#include "grids/map_file.h"
#include "io/categories.h"
#include "map_compare.h"
#include "panoptic_scenes.h"
#include "synthetic.h"

using namespace pvdb;
using namespace pvdb::testing::panoptic;
using pvdb::testing::look_at;
using pvdb::testing::Primitive;

namespace {

int count_things(const InstanceTable& table) {
  return static_cast<int>(std::count_if(table.records().begin(), table.records().end(),
                                        [](const InstanceRecord& r) { return r.is_thing; }));
}

std::filesystem::path temp_dir(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() /
           ("pvdb_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  return p;
}

// Saves the mapper's map into dir, keeping the map read back and the instance table.
void keep_map(const Mapper& mapper, const std::filesystem::path& dir, std::vector<MapFile>& maps,
              std::vector<std::string>& tables) {
  const auto path = dir / ("map" + std::to_string(maps.size()) + ".vdb");
  mapper.save(path);
  maps.push_back(load_map(path));
  tables.push_back(mapper.instances_json().dump());
}

// The two kept maps have the same instance ids (over 1000 voxels) and weights, and tables.
void check_same_instances(const std::vector<MapFile>& maps,
                          const std::vector<std::string>& tables) {
  CHECK(pvdb::testing::require_same_grid(maps[0].grids.instance, maps[1].grids.instance,
                                         "instance") > 1000);
  pvdb::testing::require_same_grid(maps[0].grids.instance_weight, maps[1].grids.instance_weight,
                                   "instance_weight");
  CHECK(maps[0].instances_json == maps[1].instances_json);
  CHECK(tables[0] == tables[1]);
}

}  // namespace

TEST_CASE("the test's category ids are ScanNet-20 things and stuff", "[panoptic]") {
  const CategorySet set = CategorySet::scannet20();
  for (int c : {kWall, kFloor}) REQUIRE_FALSE(set.find(c)->is_thing);
  for (int c : {kChair, kSofa, kTable, kPicture, kOther}) REQUIRE(set.find(c)->is_thing);
}

TEST_CASE("an object seen with a different 2D segment id in every frame keeps one 3D id",
          "[panoptic]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},
                                     {Primitive::kBox, {-0.2, -0.2, 0}, {0.2, 0.2, 0.4}, 2}};
  Mapper mapper(panoptic_options());
  std::mt19937 rng(2024);
  std::int32_t box = 0, floor = 0;
  for (int i = 0; i < 8; ++i) {
    // Viewpoints on an arc from -70 to +70 degrees around the box, alternating heights.
    const double a = (-70.0 + 20.0 * i) * M_PI / 180.0;
    const Eigen::Matrix4d pose =
        look_at({1.5 * std::sin(a), -1.5 * std::cos(a), 1.0 + 0.1 * (i % 2)}, {0, 0, 0.2});
    // The floor, the box and i % 3 pixel-less thing segments, in a random order (Fisher-Yates on
    // mt19937, whose sequence the standard fixes).
    std::vector<Labelled> labelled{{1, stuff(kFloor)}, {2, thing(kChair)}};
    for (int e = 0; e < i % 3; ++e) labelled.push_back({-1, thing(kTable)});
    for (std::size_t j = labelled.size() - 1; j > 0; --j)
      std::swap(labelled[j], labelled[rng() % (j + 1)]);
    const FrameStats stats = integrate_labelled(mapper, scene, pose, i, labelled);
    INFO("frame " << i);
    REQUIRE(stats.detections == 1);
    REQUIRE(stats.stuff_segments == 1);
    if (i == 0) {
      REQUIRE(stats.targets == 0);
      REQUIRE(stats.new_instances == 1);
      box = mapper.sample({0, 0, 0.4}).instance;
      REQUIRE(mapper.instances().is_thing(box));
      REQUIRE(mapper.instances().size() == 2);
      floor = 3 - box;  // the table's other id
      REQUIRE_FALSE(mapper.instances().is_thing(floor));
    } else {
      REQUIRE(stats.targets == 1);
      REQUIRE(stats.matches == 1);
      REQUIRE(stats.new_instances == 0);
    }
    REQUIRE(mapper.instances().size() == 2);
    CHECK(mapper.sample({0, 0, 0.4}).instance == box);     // top face centre
    CHECK(mapper.sample({0, -0.2, 0.2}).instance == box);  // face towards the arc's middle
  }
  CHECK(mapper.sample({0, -0.7, 0}).instance == floor);
  const InstanceRecord* record = mapper.instances().find(box);
  CHECK(record->first_frame == 0);
  CHECK(record->last_frame == 7);
  CHECK(record->class_votes == std::map<int, double>{{kChair, 8.0}});

  const Mesh mesh = mapper.mesh();
  int top = 0, far_floor = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f& v = mesh.vertices[i];
    const std::int32_t id = mesh.instances[i];
    // The only thing id anywhere in the map is the box's.
    if (mapper.instances().is_thing(id)) REQUIRE(id == box);
    if (std::abs(v.x()) < 0.14f && std::abs(v.y()) < 0.14f && std::abs(v.z() - 0.4f) < 0.02f) {
      ++top;
      REQUIRE(id == box);
      REQUIRE(mesh.labels[i] == kChair);
    }
    if (std::abs(v.z()) < 0.02f && std::max(std::abs(v.x()), std::abs(v.y())) > 0.5f) {
      ++far_floor;
      REQUIRE(id == floor);
      REQUIRE(mesh.labels[i] == kFloor);
    }
  }
  CHECK(top > 30);
  CHECK(far_floor > 500);
}

TEST_CASE("two objects of one class whose 2D segment indices swap every frame stay apart",
          "[panoptic]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},
                                     {Primitive::kBox, {-0.5, -0.2, 0}, {-0.1, 0.2, 0.4}, 2},
                                     {Primitive::kBox, {0.1, -0.2, 0}, {0.5, 0.2, 0.4}, 3}};
  Mapper mapper(panoptic_options());
  const Eigen::Vector3d top_a(-0.28, 0, 0.4), top_b(0.28, 0, 0.4), front_a(-0.28, -0.2, 0.2),
      front_b(0.28, -0.2, 0.2);
  std::int32_t a = 0, b = 0;
  for (int i = 0; i < 8; ++i) {
    const double angle = (-40.0 + 80.0 * i / 7) * M_PI / 180.0;
    const Eigen::Matrix4d pose =
        look_at({1.8 * std::sin(angle), -1.8 * std::cos(angle), 1.2}, {0, 0, 0.2});
    const std::vector<Labelled> labelled =
        i % 2 == 0
            ? std::vector<Labelled>{{2, thing(kChair)}, {3, thing(kChair)}, {1, stuff(kFloor)}}
            : std::vector<Labelled>{{3, thing(kChair)}, {2, thing(kChair)}, {1, stuff(kFloor)}};
    const FrameStats stats = integrate_labelled(mapper, scene, pose, i, labelled);
    INFO("frame " << i);
    REQUIRE(stats.detections == 2);
    if (i == 0) {
      REQUIRE(stats.new_instances == 2);
      a = mapper.sample(top_a).instance;
      b = mapper.sample(top_b).instance;
      REQUIRE(mapper.instances().is_thing(a));
      REQUIRE(mapper.instances().is_thing(b));
      REQUIRE(a != b);
    } else {
      REQUIRE(stats.targets == 2);
      REQUIRE(stats.matches == 2);
      REQUIRE(stats.new_instances == 0);
    }
    REQUIRE(mapper.instances().size() == 3);
    CHECK(mapper.sample(top_a).instance == a);
    CHECK(mapper.sample(front_a).instance == a);
    CHECK(mapper.sample(top_b).instance == b);
    CHECK(mapper.sample(front_b).instance == b);
  }
  const Mesh mesh = mapper.mesh();
  int on_a = 0, on_b = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f& v = mesh.vertices[i];
    if (std::abs(v.z() - 0.4f) > 0.02f || std::abs(v.y()) > 0.14f) continue;
    if (std::abs(v.x() + 0.3f) < 0.14f) {
      ++on_a;
      REQUIRE(mesh.instances[i] == a);
    }
    if (std::abs(v.x() - 0.3f) < 0.14f) {
      ++on_b;
      REQUIRE(mesh.instances[i] == b);
    }
  }
  CHECK(on_a > 30);
  CHECK(on_b > 30);
}

TEST_CASE("an object that leaves the view and returns keeps its id, a new object gets a fresh one",
          "[panoptic]") {
  // Box A at the origin, box C 3 m along x: never in view while the camera looks at A.
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},
                                     {Primitive::kBox, {-0.2, -0.2, 0}, {0.2, 0.2, 0.4}, 2},
                                     {Primitive::kBox, {2.8, -0.2, 0}, {3.2, 0.2, 0.4}, 3}};
  const std::vector<Labelled> labelled{{1, stuff(kFloor)}, {2, thing(kChair)}, {3, thing(kTable)}};
  Mapper mapper(panoptic_options());
  const Eigen::Vector3d top_a(0, 0, 0.4), top_c(3.0, 0, 0.4);
  std::vector<Eigen::Matrix4d> poses;
  for (int i = 0; i < 3; ++i)
    poses.push_back(look_at({0.3 * (i - 1), -1.5, 1.2}, {0, 0, 0.2}));  // 0-2: A
  for (int i = 0; i < 2; ++i)
    poses.push_back(look_at({0, -1.5, 1.2}, {0.5 - i, -4.0, 0}));  // 3-4: away
  for (int i = 0; i < 2; ++i)
    poses.push_back(look_at({0.6 * i - 0.3, -1.6, 1.1}, {0, 0, 0.2}));  // 5-6: A
  for (int i = 0; i < 2; ++i)
    poses.push_back(look_at({3.0 + 0.2 * i, -1.5, 1.2}, {3.0, 0, 0.2}));  // 7-8: C
  poses.push_back(look_at({1.5, -3.5, 1.8}, {1.5, 0, 0.2}));              // 9: both
  std::int32_t a = 0, c = 0;
  for (int i = 0; i < static_cast<int>(poses.size()); ++i) {
    const FrameStats stats = integrate_labelled(mapper, scene, poses[i], i, labelled);
    INFO("frame " << i);
    if (i == 0) {
      REQUIRE(stats.new_instances == 1);
      a = mapper.sample(top_a).instance;
      REQUIRE(mapper.instances().is_thing(a));
    } else if (i <= 2 || i == 5 || i == 6) {
      REQUIRE(stats.detections == 1);
      REQUIRE(stats.targets == 1);
      REQUIRE(stats.matches == 1);
      REQUIRE(stats.new_instances == 0);
    } else if (i <= 4) {
      REQUIRE(stats.detections == 0);
      REQUIRE(stats.targets == 0);
    } else if (i == 7) {
      REQUIRE(stats.detections == 1);
      REQUIRE(stats.targets == 0);
      REQUIRE(stats.new_instances == 1);
      c = mapper.sample(top_c).instance;
      REQUIRE(mapper.instances().is_thing(c));
      // Fresh: larger than every id handed out before (ids are never reused).
      for (const InstanceRecord& r : mapper.instances().records())
        if (r.id != c) REQUIRE(r.id < c);
    } else {
      REQUIRE(stats.detections == (i == 9 ? 2 : 1));
      REQUIRE(stats.matches == stats.detections);
      REQUIRE(stats.new_instances == 0);
    }
    CHECK(mapper.sample(top_a).instance == a);
    if (i >= 7) CHECK(mapper.sample(top_c).instance == c);
  }
  REQUIRE(mapper.instances().size() == 3);
  const InstanceRecord* ra = mapper.instances().find(a);
  const InstanceRecord* rc = mapper.instances().find(c);
  CHECK(ra->first_frame == 0);
  CHECK(ra->last_frame == 9);
  CHECK(ra->class_votes == std::map<int, double>{{kChair, 6.0}});  // frames 0-2, 5, 6, 9
  CHECK(rc->first_frame == 7);
  CHECK(rc->last_frame == 9);
  CHECK(rc->class_votes == std::map<int, double>{{kTable, 3.0}});
}

// A picture on a wall, its left two thirds mapped as wall in frames 0-5 (the segmenter missed it),
// then detected from the front in frames 6-19: frame 6 gives it an id holding the right third,
// the only voxels no frame had labelled. From frame 7 its detection holds the wall's voxels at 6
// votes (tallied at 4) beside the id's at 1: by weight IoU' = R / (R + 4 L) ~ 1/9 < 0.15, by
// counts R / (L + R) ~ 1/3.
namespace {
std::vector<FrameStats> late_picture(int young_frames, std::int32_t& picture, std::int32_t& left) {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, -1, 0}, 1},  // wall y = 0
                                     {Primitive::kBox, {-0.3, -0.03, 0.8}, {0.3, 0.0, 1.2}, 2}};
  MapperOptions o = panoptic_options();
  o.association.lap.young_frames = young_frames;
  Mapper mapper(o);
  std::vector<FrameStats> stats;
  for (int i = 0; i < 20; ++i) {
    // 1.5 m from the wall the view is 1.67 m wide: centred at x = -0.73 it ends at x = 0.1.
    const double x = i < 6 ? -0.73 : 0.0;
    const Segment picture_segment = i < 6 ? stuff(kWall) : thing(kPicture);
    stats.push_back(integrate_labelled(mapper, scene, look_at({x, -1.5, 1.0}, {x, 0, 1.0}), i,
                                       {{1, stuff(kWall)}, {2, picture_segment}}));
  }
  picture = mapper.sample({0.2, -0.03, 1.0}).instance;  // the right third, unseen before frame 6
  left = mapper.sample({-0.2, -0.03, 1.0}).instance;    // the left part, at the end
  return stats;
}
}  // namespace

TEST_CASE("a thing first mapped as stuff keeps the id it is born with when detected later",
          "[panoptic]") {
  std::int32_t picture = 0, left = 0;
  const std::vector<FrameStats> stats = late_picture(1, picture, left);
  REQUIRE(stats[6].detections == 1);
  REQUIRE(stats[6].new_instances == 1);
  for (int i = 7; i < 20; ++i) {
    INFO("frame " << i);
    CHECK(stats[i].detections == 1);
    CHECK(stats[i].matches == 1);
    CHECK(stats[i].new_instances == 0);
  }
  // The detections' votes took the wall's voxels over: the whole picture is one id.
  CHECK(left == picture);
  // Scored by weights alone, the id loses its next detection to a birth.
  std::int32_t by_weight = 0, left_by_weight = 0;
  const std::vector<FrameStats> weighted = late_picture(0, by_weight, left_by_weight);
  CHECK(weighted[7].matches == 0);
  CHECK(weighted[7].new_instances == 1);
}

TEST_CASE("stuff classes keep one id each and are never matched to thing detections",
          "[panoptic]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},   // floor z = 0
                                     {Primitive::kPlane, {0, 2, 0}, {0, -1, 0}, 2},  // wall y = 2
                                     {Primitive::kBox, {-0.2, 0.8, 0}, {0.2, 1.2, 0.4}, 3}};
  Mapper mapper(panoptic_options());
  const Eigen::Matrix4d room = look_at({0, -0.5, 1.3}, {0, 2, 0.3});
  const Eigen::Matrix4d down = look_at({0, -0.5, 1.5}, {0, -0.3, 0});    // floor only
  const Eigen::Matrix4d wall = look_at({2.5, 1.0, 1.0}, {2.5, 2, 1.0});  // wall only, unseen part
  // Floor points seen from the room and from above, a wall point, a point of the picture.
  const Eigen::Vector3d floor_room(0.6, 1.6, 0), floor_down(0, -0.3, 0), wall_point(0, 2, 0.8),
      picture_point(2.52, 2, 1.0);
  // A pixel rectangle repainted as one more segment (a thing painted on stuff).
  auto patch = [](int segment) {
    return [segment](cv::Mat& index, const cv::Mat&) {
      index(cv::Rect(60, 40, 40, 40)).setTo(segment);
    };
  };
  std::int32_t floor = 0, wall_id = 0, chair = 0, picture = 0, rug = 0;

  // 0: the room: wall, floor, chair.
  FrameStats s = integrate_labelled(mapper, scene, room, 0,
                                    {{2, stuff(kWall)}, {1, stuff(kFloor)}, {3, thing(kChair)}});
  REQUIRE(s.stuff_segments == 2);
  REQUIRE(s.new_instances == 1);
  floor = mapper.sample(floor_room).instance;
  wall_id = mapper.sample(wall_point).instance;
  chair = mapper.sample({0, 0.8, 0.2}).instance;
  REQUIRE(std::set<std::int32_t>{floor, wall_id, chair}.size() == 3);
  REQUIRE_FALSE(mapper.instances().is_thing(floor));
  REQUIRE_FALSE(mapper.instances().is_thing(wall_id));
  REQUIRE(mapper.instances().is_thing(chair));

  // 1: the room from elsewhere, segments in another order.
  s = integrate_labelled(mapper, scene, look_at({0.3, -0.5, 1.3}, {0, 2, 0.3}), 1,
                         {{3, thing(kChair)}, {1, stuff(kFloor)}, {2, stuff(kWall)}});
  REQUIRE(s.matches == 1);
  REQUIRE(s.new_instances == 0);
  REQUIRE(mapper.instances().size() == 3);

  // 2: the floor split into two segments of the floor class: both are the one floor id.
  s = integrate_labelled(mapper, scene, down, 2,
                         {{2, stuff(kWall)}, {1, stuff(kFloor)}, {-1, stuff(kFloor)}},
                         [](cv::Mat& index, const cv::Mat&) { index.colRange(80, 160).setTo(2); });
  REQUIRE(s.stuff_segments == 2);
  REQUIRE(s.detections == 0);
  REQUIRE(mapper.instances().size() == 3);
  CHECK(mapper.sample(floor_down).instance == floor);
  CHECK(mapper.sample({0.3, -0.3, 0}).instance == floor);

  // 3-4: a picture on a part of the wall never seen before: a new thing, then matched to itself.
  s = integrate_labelled(mapper, scene, wall, 3, {{2, stuff(kWall)}, {-1, thing(kPicture)}},
                         patch(1));
  REQUIRE(s.detections == 1);
  REQUIRE(s.targets == 0);
  REQUIRE(s.new_instances == 1);
  picture = mapper.sample(picture_point).instance;
  REQUIRE(mapper.instances().is_thing(picture));
  REQUIRE(std::set<std::int32_t>{floor, wall_id, chair, picture}.size() == 4);
  s = integrate_labelled(mapper, scene, wall, 4, {{2, stuff(kWall)}, {-1, thing(kPicture)}},
                         patch(1));
  REQUIRE(s.targets == 1);
  REQUIRE(s.matches == 1);
  CHECK(mapper.sample(picture_point).instance == picture);

  // 5: a thing segment on floor voxels that already carry the floor id: the floor is no target,
  // so the detection cannot be matched to it and becomes a new thing.
  s = integrate_labelled(mapper, scene, down, 5, {{1, stuff(kFloor)}, {-1, thing(kOther)}},
                         patch(1));
  REQUIRE(s.detections == 1);
  REQUIRE(s.targets == 0);
  REQUIRE(s.matches == 0);
  REQUIRE(s.new_instances == 1);
  rug = static_cast<std::int32_t>(mapper.instances().size());
  REQUIRE(mapper.instances().is_thing(rug));
  CHECK(mapper.instances().find(rug)->class_votes == std::map<int, double>{{kOther, 1.0}});

  // 6: the room again: same stuff ids, the chair matched, no new instance.
  s = integrate_labelled(mapper, scene, room, 6,
                         {{1, stuff(kFloor)}, {3, thing(kChair)}, {2, stuff(kWall)}});
  REQUIRE(s.matches == 1);
  REQUIRE(s.new_instances == 0);
  CHECK(mapper.sample(floor_room).instance == floor);
  CHECK(mapper.sample(wall_point).instance == wall_id);
  CHECK(mapper.sample({0, 0.8, 0.2}).instance == chair);

  // Exactly one instance per stuff class; each stuff segment with pixels voted once:
  // floor in frames 0, 1, 2 (twice), 5, 6; wall in 0, 1, 3, 4, 6 (its frame-2 segment is empty).
  const InstanceTable& t = mapper.instances();
  REQUIRE(t.size() == 5);
  CHECK(count_things(t) == 3);
  CHECK(t.find(floor)->class_votes == std::map<int, double>{{kFloor, 6.0}});
  CHECK(t.find(wall_id)->class_votes == std::map<int, double>{{kWall, 5.0}});
  CHECK(t.find(floor)->first_frame == 0);
  CHECK(t.find(floor)->last_frame == 6);
  CHECK(t.find(wall_id)->last_frame == 6);
  CHECK(t.class_of(floor, 0.45) == kFloor);
  CHECK(t.class_of(wall_id, 0.45) == kWall);
}

namespace {

// Box A (x in [-0.6, 0.3]) three times as wide as box B (x in [0.4, 0.7]), both facing a camera
// at the origin 1.5 m away. Frames 0-2 segment them cleanly (A chair, B sofa). Frame 3's
// segmenter bleeds: D1 (table) = B and the part of A right of x = -0.3; D2 (chair) = the rest of
// A. Over visible voxels, with |A| = 3 |B|:
//   IoU(D1, A) = 2/(3 + 3 - 2) = 0.5, IoU(D1, B) = 1/3, IoU(D2, A) = 1/3, IoU(D2, B) = 0.
// Greedy: D1 (larger) takes A; D2, lying wholly on A, is left with nothing and gets a new id.
// Hungarian on row-normalised P: D1 (0.6, 0.4), D2 (1, 0): D1-B + D2-A = 1.4 beats D1-A = 0.6,
// so D2 keeps A; D1 keeps B when 0.4 passes the threshold (released: 0.25 / 2) and is new under
// the paper's 1/2.
Mapper run_bleeding_segmenter(const association::AssociationOptions& association) {
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.6, -0.3, 1.5}, {0.3, 0.3, 1.7}, 1},
                                     {Primitive::kBox, {0.4, -0.3, 1.5}, {0.7, 0.3, 1.7}, 2}};
  MapperOptions o = panoptic_options();
  o.association = association;
  Mapper mapper(o);
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
    pose(0, 3) = 0.02 * (i - 1);
    const FrameStats s =
        integrate_labelled(mapper, scene, pose, i, {{1, thing(kChair)}, {2, thing(kSofa)}});
    REQUIRE(s.new_instances == (i == 0 ? 2 : 0));
  }
  REQUIRE(mapper.sample({-0.4, 0, 1.52}).instance == 1);
  REQUIRE(mapper.sample({0.56, 0, 1.52}).instance == 2);
  // Pixel column of x = -0.3 on the face at z = 1.5: 79.5 - 144 * 0.2 = 50.7.
  const FrameStats s =
      integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), 3,
                         {{1, thing(kTable)}, {-1, thing(kChair)}, {2, thing(kTable)}},
                         [](cv::Mat& index, const cv::Mat& ids) {
                           for (int v = 0; v < index.rows; ++v)
                             for (int u = 0; u < index.cols; ++u) {
                               if (ids.at<int>(v, u) == 2) index.at<int>(v, u) = 0;
                               if (ids.at<int>(v, u) == 1 && u < 51) index.at<int>(v, u) = 1;
                             }
                         });
  REQUIRE(s.detections == 2);
  REQUIRE(s.targets == 2);
  return mapper;
}

}  // namespace

TEST_CASE("greedy gives a detection lying wholly on an instance a new id, Hungarian does not",
          "[panoptic][greedy]") {
  association::AssociationOptions greedy;
  greedy.method = association::Method::kGreedy;
  Mapper g = run_bleeding_segmenter(greedy);
  REQUIRE(g.instances().size() == 3);
  CHECK(g.instances().find(3)->class_votes == std::map<int, double>{{kChair, 1.0}});  // D2 new
  CHECK(g.instances().find(3)->first_frame == 3);
  CHECK(g.instances().find(1)->class_votes == std::map<int, double>{{kChair, 3.0}, {kTable, 1.0}});
  CHECK(g.instances().find(2)->class_votes == std::map<int, double>{{kSofa, 3.0}});

  association::AssociationOptions released;
  released.method = association::Method::kHungarian;
  released.rule = association::ThresholdRule::kReleased;
  Mapper h = run_bleeding_segmenter(released);
  REQUIRE(h.instances().size() == 2);
  CHECK(h.instances().find(1)->class_votes == std::map<int, double>{{kChair, 4.0}});  // D2 -> A
  CHECK(h.instances().find(2)->class_votes == std::map<int, double>{{kSofa, 3.0}, {kTable, 1.0}});

  association::AssociationOptions paper;
  paper.method = association::Method::kHungarian;
  Mapper p = run_bleeding_segmenter(paper);  // paper threshold
  REQUIRE(p.instances().size() == 3);
  CHECK(p.instances().find(1)->class_votes == std::map<int, double>{{kChair, 4.0}});  // D2 -> A
  CHECK(p.instances().find(3)->class_votes == std::map<int, double>{{kTable, 1.0}});  // D1 new
  CHECK(p.instances().find(2)->class_votes == std::map<int, double>{{kSofa, 3.0}});
}

TEST_CASE("a detection overlapping two instances equally: matched at the paper's 1/n, new at 0.99",
          "[panoptic][threshold]") {
  // Mirror-image boxes; frame 2 has one detection covering both (P = 0.5 each, n = 2).
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.5, -0.3, 1.5}, {-0.05, 0.3, 1.7}, 1},
                                     {Primitive::kBox, {0.05, -0.3, 1.5}, {0.5, 0.3, 1.7}, 2}};
  auto run = [&](association::ThresholdRule rule, double value) {
    MapperOptions o = panoptic_options();
    o.association.method = association::Method::kHungarian;
    o.association.rule = rule;
    o.association.value = value;
    Mapper mapper(o);
    for (int i = 0; i < 2; ++i)
      integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i,
                         {{1, thing(kChair)}, {2, thing(kChair)}});
    REQUIRE(mapper.instances().size() == 2);
    // The two instances are the same size to within 5 % (pixel rounding at the silhouettes, on
    // pixel boundaries in this aligned scene, breaks the mirror symmetry by a few percent), so P
    // is about (0.5, 0.5): far below 0.99.
    const nlohmann::json j = mapper.instances_json();
    const double va = j["instances"][0]["voxels"].get<double>(),
                 vb = j["instances"][1]["voxels"].get<double>();
    REQUIRE(std::abs(va - vb) < 0.05 * va);
    const FrameStats s = integrate_labelled(
        mapper, scene, Eigen::Matrix4d::Identity(), 2, {{1, thing(kTable)}, {2, thing(kTable)}},
        [](cv::Mat& index, const cv::Mat&) { index.setTo(0, index == 1); });
    REQUIRE(s.detections == 1);
    REQUIRE(s.targets == 2);
    return std::make_pair(s, std::move(mapper));
  };
  {
    auto [s, mapper] = run(association::ThresholdRule::kPaper, 0);
    CHECK(s.matches == 1);
    CHECK(s.new_instances == 0);
    CHECK(mapper.instances().size() == 2);
    CHECK(mapper.instances().find(1)->class_votes.count(kTable) +
              mapper.instances().find(2)->class_votes.count(kTable) ==
          1);
  }
  {
    auto [s, mapper] = run(association::ThresholdRule::kFixed, 0.99);
    CHECK(s.matches == 0);
    CHECK(s.new_instances == 1);
    REQUIRE(mapper.instances().size() == 3);
    CHECK(mapper.instances().find(3)->class_votes == std::map<int, double>{{kTable, 1.0}});
    CHECK(mapper.instances().find(3)->first_frame == 2);
  }
}

TEST_CASE("panoptic map and instance table are identical with 1 and 2 threads",
          "[panoptic][determinism]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},
                                     {Primitive::kBox, {-0.5, -0.2, 0}, {-0.1, 0.2, 0.4}, 2},
                                     {Primitive::kBox, {0.1, -0.2, 0}, {0.5, 0.2, 0.4}, 3},
                                     {Primitive::kSphere, {0, 0.6, 0.25}, {0.25, 0, 0}, 4}};
  const auto dir = temp_dir("panoptic_determinism");
  std::vector<MapFile> maps;
  std::vector<std::string> tables;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    Mapper mapper(panoptic_options());
    for (int i = 0; i < 10; ++i) {
      const double angle = (-60.0 + 12.0 * i) * M_PI / 180.0;
      // Segments swap and a bleeding edge alternates, so votes subtract and flip somewhere.
      std::vector<Labelled> labelled{{2, thing(kChair)},
                                     {3, thing(i % 3 ? kChair : kSofa)},
                                     {4, thing(kTable)},
                                     {1, stuff(kFloor)}};
      if (i % 2) std::swap(labelled[0], labelled[1]);
      integrate_labelled(
          mapper, scene,
          look_at({2.0 * std::sin(angle), -2.0 * std::cos(angle), 1.3}, {0, 0.2, 0.2}), i, labelled,
          [i](cv::Mat& index, const cv::Mat&) {
            if (i % 2) index.colRange(70, 80).setTo(2);
          });
    }
    keep_map(mapper, dir, maps, tables);
  }
  check_same_instances(maps, tables);
  // Three boxes-and-sphere things plus the floor, whatever the flips.
  CHECK(nlohmann::json::parse(tables[0])["instances"].size() >= 4);
  std::filesystem::remove_all(dir);
}

TEST_CASE("segment ids out of range are void: the same map as those pixels at -1", "[panoptic]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 0}, {0, 0, 1}, 1},
                                     {Primitive::kBox, {-0.5, -0.2, 0}, {-0.1, 0.2, 0.4}, 2},
                                     {Primitive::kBox, {0.1, -0.2, 0}, {0.5, 0.2, 0.4}, 3}};
  const auto dir = temp_dir("panoptic_out_of_range");
  std::vector<MapFile> maps;
  std::vector<std::string> tables;
  // Ids 3 (one past the segments), 1000 and -7 painted over parts of both boxes, or -1 there.
  for (const std::vector<int>& painted :
       {std::vector<int>{3, 1000, -7}, std::vector<int>{-1, -1, -1}}) {
    Mapper mapper(panoptic_options());
    for (int i = 0; i < 4; ++i) {
      const double angle = (-20.0 + 12.0 * i) * M_PI / 180.0;
      const FrameStats s = integrate_labelled(
          mapper, scene, look_at({2.0 * std::sin(angle), -2.0 * std::cos(angle), 1.3}, {0, 0, 0.2}),
          i, {{2, thing(kChair)}, {3, thing(kTable)}, {1, stuff(kFloor)}},
          [&painted](cv::Mat& index, const cv::Mat&) {
            index(cv::Rect(50, 50, 12, 12)).setTo(painted[0]);
            index(cv::Rect(100, 50, 12, 12)).setTo(painted[1]);
            index(cv::Rect(75, 70, 10, 10)).setTo(painted[2]);
          });
      REQUIRE(s.detections == 2);
    }
    keep_map(mapper, dir, maps, tables);
  }
  check_same_instances(maps, tables);
  std::filesystem::remove_all(dir);
}

TEST_CASE(
    "segments under --min-segment-pixels: their pixels with valid depth, counted across "
    "holes and neighbours",
    "[panoptic][segments]") {
  // A wall facing the camera; a patch of it split into two thing segments in alternating column
  // pairs, every third column a depth hole, and a stuff segment around them. Each segment is kept
  // exactly when its pixel count with valid depth (counted here pixel by pixel) reaches the
  // minimum.
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 2.0}, {0, 0, -1}, 1}};
  const Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  const auto r = pvdb::testing::render(scene, kCamera, pose);
  cv::Mat depth = r.depth.clone();
  SegmentationFrame seg;
  seg.segments = {thing(kChair), thing(kTable), stuff(kWall)};
  seg.segment_index = cv::Mat(depth.rows, depth.cols, CV_32S, cv::Scalar(2));
  std::vector<int> valid(3, 0);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const bool patch = v >= 40 && v < 50 && u >= 60 && u < 80;
      if (patch) seg.segment_index.at<int>(v, u) = (u / 2) % 2;
      if (patch && u % 3 == 0) depth.at<float>(v, u) = 0;
      if (depth.at<float>(v, u) > 0) ++valid[seg.segment_index.at<int>(v, u)];
    }
  REQUIRE(valid[0] == 70);  // columns 60, 61, 64, 65, ..., 76, 77 but the holes 60, 69, 72
  REQUIRE(valid[1] == 60);
  auto kept = [&](int min_pixels) {
    MapperOptions o = panoptic_options();
    o.min_segment_pixels = min_pixels;
    Mapper mapper(o);
    FrameInput in;
    in.depth = depth;
    in.intrinsics = kCamera;
    in.camera_to_world = pose;
    in.segmentation = &seg;
    const FrameStats s = mapper.integrate(in);
    return std::make_pair(s.detections, s.stuff_segments);
  };
  CHECK(kept(60) == std::make_pair(2, 1));
  CHECK(kept(61) == std::make_pair(1, 1));  // the table's 60 pixels fall short
  CHECK(kept(70) == std::make_pair(1, 1));
  CHECK(kept(71) == std::make_pair(0, 1));
  CHECK(kept(valid[2]) == std::make_pair(0, 1));
  CHECK(kept(valid[2] + 1) == std::make_pair(0, 0));
}
