// Online instance merging through the Mapper: an object whose two halves were first seen apart
// (so they got two ids, of one class or two) and then seen whole ends with one id holding the
// summed votes; the merge is recorded and the result is the same for 1 and 2 threads. After the
// last frame, a fragment that at most --fragment-frames later frames matched joins the instance
// of its class it touches, and an id whose voxels lie in separate pieces gives each large piece an
// id of its own.
#include <tbb/global_control.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "engine/instance_pieces.h"
#include "engine/integrator.h"
#include "engine/mapper.h"
#include "grids/map_file.h"
#include "map_compare.h"
#include "panoptic_scenes.h"

using namespace pvdb;
using namespace pvdb::testing::panoptic;
using pvdb::testing::Primitive;

namespace {

// A sofa-sized box straight ahead (x in [-0.4, 0.4] m at 1.5 m: pixel columns 41 to 118, split
// at column 80 by x = 0). Frames 0-4 label only its left half, frames 5-9 only its right half
// (the other half shows void) as `right_category`, frames 10-13 all of it as a sofa.
Mapper run_sofa(bool merge, int right_category = kSofa) {
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  MapperOptions o = panoptic_options();
  o.merge_instances = merge;
  Mapper mapper(o);
  for (int i = 0; i < 14; ++i) {
    const int category = i >= 5 && i < 10 ? right_category : kSofa;
    const FrameStats s =
        integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, {{1, thing(category)}},
                           [i](cv::Mat& index, const cv::Mat&) {
                             if (i < 5)
                               index.colRange(80, index.cols).setTo(-1);
                             else if (i < 10)
                               index.colRange(0, 80).setTo(-1);
                           });
    REQUIRE(s.detections == 1);
    // Each half starts an instance when first labelled; everything else matches.
    CHECK(s.new_instances == (i == 0 || i == 5 ? 1 : 0));
  }
  return mapper;
}

// A sofa-sized box whose right half (from column 80) shows void except in frames 6 to `last`,
// where it is a second detection of `right_category`: a new id in frame 6, matched in the frames
// after it. Instances matched in at most `fragment_frames` frames after their first are absorbed.
Mapper run_fragment(int right_category, bool absorb, int last = 6, int fragment_frames = 0) {
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  MapperOptions o = panoptic_options();
  o.absorb_fragments = absorb;
  o.fragment_frames = fragment_frames;
  Mapper mapper(o);
  for (int i = 0; i < 10; ++i) {
    const bool parted = i >= 6 && i <= last;
    std::vector<Labelled> labelled{{1, thing(kSofa)}};
    if (parted) labelled.push_back({-1, thing(right_category)});
    integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                       [parted](cv::Mat& index, const cv::Mat&) {
                         cv::Mat right = index.colRange(80, index.cols);
                         right.setTo(parted ? 1 : -1, right == 0);
                       });
  }
  return mapper;
}

// The sofa box: frames 0-4 label its left half (columns < 80), 5-9 its right half, as two ids;
// then one detection covers it whole in frames 10, 15 and 16 and two detections meeting at
// column 80 hold its halves in frames 11-14 (a segmenter's split, whose pieces touch).
Mapper run_touching_split(bool count_touching, int min_together = 3) {
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  MapperOptions o = panoptic_options();
  o.merge.count_touching_apart = count_touching;
  o.merge.min_together = min_together;
  Mapper mapper(o);
  for (int i = 0; i < 17; ++i) {
    const bool split = i >= 11 && i <= 14;
    std::vector<Labelled> labelled{{1, thing(kSofa)}};
    if (split) labelled.push_back({-1, thing(kSofa)});
    integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                       [i, split](cv::Mat& index, const cv::Mat&) {
                         cv::Mat left = index.colRange(0, 80),
                                 right = index.colRange(80, index.cols);
                         if (i < 5) right.setTo(-1);
                         if (i >= 5 && i < 10) left.setTo(-1);
                         if (split) right.setTo(1, right == 0);
                       });
  }
  return mapper;
}

// The sofa box with columns from 100 showing void, except in frame 6, where columns from 70 are a
// second detection of `part_category` (a class swap on a split): 30 of its 49 columns lie on the
// sofa's id, the rest is new and takes the id born for it.
Mapper run_born_inside(int part_category, double fragment_inside) {
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  MapperOptions o = panoptic_options();
  o.fragment_inside = fragment_inside;
  Mapper mapper(o);
  for (int i = 0; i < 10; ++i) {
    std::vector<Labelled> labelled{{1, thing(kSofa)}};
    if (i == 6) labelled.push_back({-1, thing(part_category)});
    integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                       [i](cv::Mat& index, const cv::Mat&) {
                         if (i == 6) {
                           cv::Mat part = index.colRange(70, index.cols);
                           part.setTo(1, part == 0);
                         } else {
                           index.colRange(100, index.cols).setTo(-1);
                         }
                       });
  }
  return mapper;
}

// Two objects of one chair class (primitives 1 and 2) before a stuff wall (3): frames 0-4 label
// the first, 5-9 the second (each born when first labelled), 10-13 one detection covers both, as a
// segmenter merging neighbours would; frame i is seen from pose_of(i). Returns the merges.
std::pair<int, Mapper> run_pair(const std::vector<Primitive>& scene, const MapperOptions& o,
                                const std::function<Eigen::Matrix4d(int)>& pose_of) {
  Mapper mapper(o);
  int merges = 0;
  for (int i = 0; i < 14; ++i) {
    const int shown = i < 5 ? 1 : 2;
    const FrameStats s = integrate_labelled(mapper, scene, pose_of(i), i,
                                            {{shown, thing(kChair)}, {3, stuff(kWall)}},
                                            [i](cv::Mat& index, const cv::Mat& ids) {
                                              if (i >= 10) index.setTo(0, ids == 1);
                                            });
    REQUIRE(s.detections == 1);
    CHECK(s.new_instances == (i == 0 || i == 5 ? 1 : 0));
    merges += s.merges;
  }
  return std::make_pair(merges, std::move(mapper));
}

}  // namespace

TEST_CASE("instance contacts count face neighbours of the flagged ids", "[panoptic][fragments]") {
  MapSettings settings;
  settings.with_color = false;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapGrids grids = MapGrids::create(settings);
    auto& ids = grids.instance->tree();
    // Id 5 at (0,0,0) and (1,0,0); id 7 at (2,0,0) and (0,1,0); id 9 across a leaf border at
    // (-1,0,0); id 3 far away at (20,20,20), touching nothing.
    ids.setValue({0, 0, 0}, 5);
    ids.setValue({1, 0, 0}, 5);
    ids.setValue({2, 0, 0}, 7);
    ids.setValue({0, 1, 0}, 7);
    ids.setValue({-1, 0, 0}, 9);
    ids.setValue({20, 20, 20}, 3);
    std::vector<char> of(10, 0);
    of[5] = of[3] = 1;
    using Contacts = std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t>;
    // (0,0,0) touches 7 above and 9 behind; (1,0,0) touches 7 ahead.
    CHECK(instance_contacts(grids, of) == Contacts{{{5, 7}, 2}, {{5, 9}, 1}});
    of.assign(10, 0);
    of[7] = 1;
    CHECK(instance_contacts(grids, of) == Contacts{{{7, 5}, 2}});
  }
}

TEST_CASE("an instance's contact share counts its face neighbours inside a box of leaves",
          "[panoptic][merge]") {
  MapSettings settings;
  settings.with_color = false;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapGrids grids = MapGrids::create(settings);
    auto& ids = grids.instance->tree();
    // Id 5 at (0,0,0), (1,0,0) and (0,0,9) (another leaf); id 7 at (2,0,0) and (0,1,0); id 9
    // across a leaf border at (-1,0,0) and beside (0,0,9) at (0,0,10); id 3 far away.
    for (const openvdb::Coord& c :
         {openvdb::Coord(0, 0, 0), openvdb::Coord(1, 0, 0), openvdb::Coord(0, 0, 9)})
      ids.setValue(c, 5);
    ids.setValue({2, 0, 0}, 7);
    ids.setValue({0, 1, 0}, 7);
    ids.setValue({-1, 0, 0}, 9);
    ids.setValue({0, 0, 10}, 9);
    ids.setValue({20, 20, 20}, 3);
    // 5's four contacts: 7 twice, 9 twice (one across a leaf border, one in the leaf at z 8).
    const InstanceContact all =
        instance_contact(grids, 5, 7, openvdb::CoordBBox({0, 0, 0}, {0, 0, 8}));
    CHECK(all.with == 2);
    CHECK(all.with_any == 4);
    // Only the leaves whose origins the box holds are visited: the first leaf alone.
    const InstanceContact first =
        instance_contact(grids, 5, 9, openvdb::CoordBBox({0, 0, 0}, {0, 0, 0}));
    CHECK(first.with == 1);
    CHECK(first.with_any == 3);
    // A box too large to probe falls back to every leaf, with the same counts.
    const openvdb::CoordBBox huge({-80000, -80000, -80000}, {80000, 80000, 80000});
    const InstanceContact everywhere = instance_contact(grids, 5, 9, huge);
    CHECK(everywhere.with == 2);
    CHECK(everywhere.with_any == 4);
    const InstanceContact lone = instance_contact(grids, 3, 5, huge);
    CHECK(lone.with + lone.with_any == 0);
    CHECK(instance_contact(grids, 5, 7, openvdb::CoordBBox()).with_any == 0);  // empty box
  }
}

TEST_CASE("instance extents box the leaves holding each id; a merge relabels only those",
          "[panoptic][merging]") {
  MapSettings settings;
  settings.with_color = false;
  MapGrids grids = MapGrids::create(settings);
  auto& ids = grids.instance->tree();
  // Id 4 in the leaves at (0,0,0), (8,0,16) and (-8,0,0); id 6 twice in the leaf at (40,40,40).
  ids.setValue({1, 2, 3}, 4);
  ids.setValue({9, 7, 17}, 4);
  ids.setValue({-1, 0, 0}, 4);
  ids.setValue({40, 41, 47}, 6);
  ids.setValue({42, 40, 40}, 6);
  const std::vector<openvdb::CoordBBox> extents = instance_extents(grids);
  REQUIRE(extents.size() == 7);
  CHECK(extents[4] == openvdb::CoordBBox({-8, 0, 0}, {8, 0, 16}));
  CHECK(extents[6] == openvdb::CoordBBox({40, 40, 40}, {40, 40, 40}));
  CHECK(extents[5].empty());
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapGrids copy = MapGrids::create(settings);
    copy.instance->setTree(grids.instance->tree().copy());
    // Id 4's three voxels become 6; the probe visits only the leaves in id 4's box.
    CHECK(relabel_instance(copy, 4, 6, extents[4]) == 3);
    CHECK(copy.instance->tree().getValue({9, 7, 17}) == 6);
    CHECK(copy.instance->tree().getValue({-1, 0, 0}) == 6);
    CHECK(count_instance_voxels(copy)[6] == 5);
    // A box that misses a leaf of the id leaves it: the box is what the caller promises.
    copy.instance->setTree(grids.instance->tree().copy());
    CHECK(relabel_instance(copy, 4, 6, openvdb::CoordBBox({0, 0, 0}, {8, 0, 16})) == 2);
    CHECK(copy.instance->tree().getValue({-1, 0, 0}) == 4);
    // A box too large to probe leaf by leaf falls back to one pass over every leaf.
    copy.instance->setTree(grids.instance->tree().copy());
    const openvdb::CoordBBox huge({-(1 << 20), -(1 << 20), -(1 << 20)},
                                  {1 << 20, 1 << 20, 1 << 20});
    CHECK(relabel_instance(copy, 4, 6, huge) == 3);
    CHECK(relabel_instance(copy, 6, 4, openvdb::CoordBBox()) == 0);  // empty box: nothing held
  }
}

TEST_CASE("a fragment few later frames matched joins the instance of its class it touches",
          "[panoptic][fragments]") {
  const Eigen::Vector3d left(-0.2, 0, 1.5), right(0.2, 0, 1.5);
  {
    Mapper kept = run_fragment(kSofa, false);
    REQUIRE(kept.sample(left).instance == 1);
    REQUIRE(kept.sample(right).instance == 2);  // born in frame 6, never matched again
    CHECK(kept.instances().find(2)->whole_frames == 0);
  }
  Mapper mapper = run_fragment(kSofa, true);
  const std::int64_t left_voxels = mapper.instances().find(1)->voxels;
  const std::int64_t right_voxels = mapper.instances().find(2)->voxels;
  REQUIRE(right_voxels > 100);
  CHECK(mapper.absorb_fragments() == 1);
  CHECK(mapper.sample(right).instance == 1);
  CHECK(mapper.instances().find(2)->merged_into == 1);
  CHECK(mapper.instances().find(1)->voxels == left_voxels + right_voxels);
  CHECK(mapper.absorb_fragments() == 0);  // nothing left to absorb
  // Another class is another object: it stays.
  Mapper other = run_fragment(kTable, true);
  CHECK(other.absorb_fragments() == 0);
  CHECK(other.sample(right).instance == 2);
  // Seen apart in frames 6 to 8 (matched in two frames after its first): a fragment only when
  // fragment_frames allows two.
  Mapper twice = run_fragment(kSofa, true, 8, 1);
  REQUIRE(twice.instances().find(2)->whole_frames == 2);
  CHECK(twice.absorb_fragments() == 0);
  CHECK(twice.sample(right).instance == 2);
  Mapper allowed = run_fragment(kSofa, true, 8, 2);
  CHECK(allowed.absorb_fragments() == 1);
  CHECK(allowed.sample(right).instance == 1);
  // The other methods count no matched frames: nothing is a fragment to them.
  MapperOptions o = panoptic_options();
  o.association.method = association::Method::kGreedy;
  CHECK(Mapper(o).absorb_fragments() == 0);
}

TEST_CASE("uncounted, frames apart whose detections touch do not hold back a merge",
          "[panoptic][merging]") {
  const Eigen::Vector3d left(-0.2, 0, 1.5), right(0.2, 0, 1.5);
  // Counted, the four split frames outweigh the three whole ones (3 < 1.5 x 4): two ids stay.
  Mapper counted = run_touching_split(true);
  REQUIRE(counted.sample(left).instance == 1);
  REQUIRE(counted.sample(right).instance == 2);
  const PairCounts& counts = counted.instances().pair_counts().at({1, 2});
  CHECK(counts.together == 3);
  CHECK(counts.apart == 4);
  CHECK(counts.apart_touching == 0);  // not measured when it would not matter
  // Measured (a merge kept off by min_together): all four, each after frame 10 covered the pair.
  Mapper measured = run_touching_split(false, 4);
  CHECK(measured.instances().pair_counts().at({1, 2}).apart_touching == 4);
  CHECK(measured.sample(right).instance == 2);
  // Not counted, the halves merge, with the summed votes.
  Mapper merged = run_touching_split(false);
  CHECK(merged.sample(left).instance == merged.sample(right).instance);
  const std::int32_t kept = merged.sample(left).instance;
  const std::int32_t gone = kept == 1 ? 2 : 1;
  CHECK(merged.instances().find(gone)->merged_into == kept);
  CHECK(merged.instances().pair_counts().count({1, 2}) == 0);
  CHECK(merged.instances().find(kept)->class_votes.at(kSofa) ==
        counted.instances().find(1)->class_votes.at(kSofa) +
            counted.instances().find(2)->class_votes.at(kSofa));
}

TEST_CASE("a fragment born on an instance joins it whatever its class", "[panoptic][fragments]") {
  const Eigen::Vector3d sofa(-0.2, 0, 1.5), part(0.35, 0, 1.5);
  Mapper mapper = run_born_inside(kTable, 0.5);
  REQUIRE(mapper.instances().size() == 2);
  const InstanceRecord* fragment = mapper.instances().find(2);
  CHECK(fragment->born_inside == 1);  // 30 of 49 columns: 0.61 >= 0.5
  CHECK(fragment->whole_frames == 0);
  REQUIRE(mapper.sample(part).instance == 2);
  REQUIRE(mapper.instances().class_of(2, 0.45) == kTable);
  const std::int64_t voxels = mapper.instances().find(1)->voxels + fragment->voxels;
  CHECK(mapper.absorb_fragments() == 1);
  CHECK(mapper.sample(part).instance == 1);
  CHECK(mapper.sample(sofa).instance == 1);
  CHECK(mapper.instances().find(1)->voxels == voxels);
  CHECK(mapper.instances().class_of(1, 0.45) == kSofa);  // 10 sofa votes against 1
  // Below the share, or with the rule off, another class is another object: it stays.
  for (const double share : {0.7, 0.0}) {
    Mapper kept = run_born_inside(kTable, share);
    CHECK(kept.instances().find(2)->born_inside == 0);
    CHECK(kept.absorb_fragments() == 0);
    CHECK(kept.sample(part).instance == 2);
  }
}

TEST_CASE("the weighted IoU leaves an instance with the detection on its established voxels",
          "[panoptic][lap]") {
  // The box's left half (columns < 80) is an object seen alone in frames 0-4 (the right half shows
  // void); frame 5 detects both halves as one segment (a merged detection), which paints the right
  // half with the left's id at weight 1; frames 6-9 detect the halves apart. By voxel counts the
  // two halves overlap instance 1 about equally and the right one (a column wider) takes it in
  // frame 6, the left joins as its part, and once parts outnumber a third of the whole frames
  // (frame 8) the left starts new instances: its voxels lose a vote in frames 8 and 9 (8 -> 6).
  // Weighted by instance weight (5-6 votes, capped at 4, against 1) the left half keeps it.
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  const Eigen::Vector3d left(-0.2, 0, 1.5);
  auto run = [&](bool weighted) {
    MapperOptions o = panoptic_options();
    o.association.lap.weighted_iou = weighted;
    Mapper mapper(o);
    for (int i = 0; i < 10; ++i) {
      std::vector<Labelled> labelled{{1, thing(kSofa)}};
      if (i >= 6) labelled.push_back({-1, thing(kSofa)});
      integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                         [i](cv::Mat& index, const cv::Mat&) {
                           cv::Mat half = index.colRange(80, index.cols);
                           if (i < 5) half.setTo(-1, half == 0);
                           if (i >= 6) half.setTo(1, half == 0);
                         });
    }
    return mapper;
  };
  CHECK(MapperOptions().association.lap.weighted_iou);  // the default
  const Mapper weighted = run(true);
  CHECK(weighted.sample(left).instance == 1);
  CHECK(weighted.sample(left).instance_weight == 10.0f);
  const Mapper counted = run(false);
  CHECK(counted.sample(left).instance == 1);
  CHECK(counted.sample(left).instance_weight == 6.0f);
}

TEST_CASE("two ids of one object first seen apart merge into one with the summed votes",
          "[panoptic][merge]") {
  const Eigen::Vector3d left(-0.2, 0, 1.5), right(0.2, 0, 1.5);
  {
    const Mapper separate = run_sofa(false);
    REQUIRE(separate.instances().size() == 2);
    CHECK(separate.sample(left).instance == 1);
    CHECK(separate.sample(right).instance == 2);  // votes alone have not flipped it yet
  }
  const Mapper mapper = run_sofa(true);
  REQUIRE(mapper.instances().size() == 2);
  const std::int32_t kept = mapper.sample(left).instance;
  REQUIRE(kept != 0);
  CHECK(mapper.sample(right).instance == kept);
  const std::int32_t gone = kept == 1 ? 2 : 1;
  const InstanceRecord* survivor = mapper.instances().find(kept);
  const InstanceRecord* merged = mapper.instances().find(gone);
  CHECK(merged->merged_into == kept);
  CHECK(merged->voxels == 0);
  CHECK(merged->class_votes.empty());
  // 5 + 5 frames of halves and 4 whole frames, one vote each: all on the survivor.
  CHECK(survivor->class_votes == std::map<int, double>{{kSofa, 14.0}});
  CHECK(survivor->first_frame == 0);
  CHECK(survivor->last_frame == 13);

  // instances.json: the survivor owns every labelled voxel; the merged id is recorded as such.
  const nlohmann::json j = mapper.instances_json();
  REQUIRE(j["instances"].size() == 2);
  std::int64_t owned = 0;
  for (const auto& item : j["instances"]) {
    if (item["id"] == gone) {
      CHECK(item["merged_into"] == kept);
      CHECK(item["voxels"] == 0);
    } else {
      owned = item["voxels"].get<std::int64_t>();
    }
  }
  CHECK(owned > 200);
}

TEST_CASE("the contact rule keeps two chairs one detection covered apart, and merges the sofa",
          "[panoptic][merge]") {
  // Two chair-sized boxes 0.3 m apart (more than two truncations: their labelled voxels never
  // touch) before a wall, seen from the front (run_pair's frames).
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.45, -0.25, 1.5}, {-0.15, 0.25, 1.8}, 1},
                                     {Primitive::kBox, {0.15, -0.25, 1.5}, {0.45, 0.25, 1.8}, 2},
                                     {Primitive::kPlane, {0, 0, 2.1}, {0, 0, -1}, 3}};
  const auto run = [&](double min_contact_share) {
    MapperOptions o = panoptic_options();
    o.merge.min_contact_share = min_contact_share;
    return run_pair(scene, o, [](int) { return Eigen::Matrix4d::Identity(); });
  };
  const Eigen::Vector3d left(-0.3, 0, 1.5), right(0.3, 0, 1.5);
  {
    const auto [merges, mapper] = run(0.0);  // counts alone: together 3 frames, apart none
    CHECK(merges == 1);
    CHECK(mapper.sample(left).instance == mapper.sample(right).instance);
  }
  const auto [merges, mapper] = run(0.25);
  CHECK(merges == 0);
  const std::int32_t a = mapper.sample(left).instance, b = mapper.sample(right).instance;
  CHECK(a != 0);
  CHECK(b != 0);
  CHECK(a != b);
  // Each chair was matched while the other was in view at void pixels: excluded, so the
  // contact rule holds for them (the test below merges two pieces nothing excluded).
  CHECK(mapper.instances().pair_counts().at({std::min(a, b), std::max(a, b)}).excluded >= 4);
  // The sofa's halves share their boundary: they still merge under the rule (the default).
  CHECK(association::MergeOptions().min_contact_share == 0.25);
  const Mapper sofa = run_sofa(true);
  CHECK(sofa.sample({-0.2, 0, 1.5}).instance == sofa.sample({0.2, 0, 1.5}).instance);
}

TEST_CASE("two pieces of one object seen from opposite sides merge though they never touch",
          "[panoptic][merge]") {
  // Two panels 0.3 m apart on a wall (their voxels border the wall's more than each other's):
  // frames 0-4 look from x = -0.9 m, where only the left panel is in view, frames 5-9 from
  // x = +0.9 m, only the right one (as the two sides of a toilet are seen from its two sides),
  // frames 10-13 from the middle, one detection covering both. No frame saw them apart, none
  // matched one while the other was in view outside its detection: one object, though their
  // voxels share no face.
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.45, -0.25, 1.5}, {-0.15, 0.25, 1.52}, 1},
                                     {Primitive::kBox, {0.15, -0.25, 1.5}, {0.45, 0.25, 1.52}, 2},
                                     {Primitive::kPlane, {0, 0, 1.53}, {0, 0, -1}, 3}};
  const auto run = [&](bool unexcluded) {
    MapperOptions o = panoptic_options();
    o.merge.contact_unless_unexcluded = unexcluded;
    return run_pair(scene, o, [](int i) {
      Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
      pose(0, 3) = i < 5 ? -0.9 : i < 10 ? 0.9 : 0.0;
      return pose;
    });
  };
  const Eigen::Vector3d left(-0.3, 0, 1.5), right(0.3, 0, 1.5);
  {
    const auto [merges, mapper] = run(false);  // the contact rule alone keeps them apart
    CHECK(merges == 0);
    CHECK(mapper.sample(left).instance != mapper.sample(right).instance);
  }
  const auto [merges, mapper] = run(true);
  CHECK(merges == 1);
  const std::int32_t kept = mapper.sample(left).instance;
  CHECK(kept != 0);
  CHECK(mapper.sample(right).instance == kept);
  const InstanceRecord* survivor = mapper.instances().find(kept);
  REQUIRE(survivor != nullptr);
  CHECK(survivor->class_votes.at(kChair) >= 12.0);
}

TEST_CASE("two ids of one object merge though their votes give them different classes",
          "[panoptic][merge]") {
  // The right half was a chair in its 5 frames: two ids of two classes until the whole sofa
  // covers both. The merged instance holds both ids' votes, and the sum decides its class.
  const Mapper mapper = run_sofa(true, kChair);
  const std::int32_t kept = mapper.sample({-0.2, 0, 1.5}).instance;
  REQUIRE(kept != 0);
  CHECK(mapper.sample({0.2, 0, 1.5}).instance == kept);
  const InstanceRecord* survivor = mapper.instances().find(kept);
  CHECK(survivor->class_votes == std::map<int, double>{{kChair, 5.0}, {kSofa, 9.0}});
  CHECK(mapper.instances().class_of(kept, 0.45) == kSofa);
  CHECK(mapper.instances().find(kept == 1 ? 2 : 1)->merged_into == kept);
}

TEST_CASE("merging gives the same map and table with 1 and 2 threads", "[panoptic][merge]") {
  const auto dir =
      std::filesystem::temp_directory_path() / ("pvdb_test_merging_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::vector<std::string> tables;
  std::vector<MapFile> maps;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    const Mapper mapper = run_sofa(true);
    REQUIRE(mapper.instances().find(1)->merged_into + mapper.instances().find(2)->merged_into != 0);
    tables.push_back(mapper.instances().to_json(0.45).dump());
    const auto path = dir / ("map" + std::to_string(threads) + ".vdb");
    mapper.save(path);
    // Loading recounts every instance's voxels from the grid: the counts kept frame by frame
    // (votes, merges) must equal them.
    CHECK(Mapper::load(path).instances_json() == mapper.instances_json());
    maps.push_back(load_map(path));
  }
  CHECK(tables[0] == tables[1]);
  pvdb::testing::require_same_grids(maps[0].grids, maps[1].grids);
  std::filesystem::remove_all(dir);
}

TEST_CASE("the parts of a split object that join their instance vote once a frame",
          "[panoptic][votes]") {
  // Frames 0-9 show the sofa as one detection; frames 10 and 11 split it at column 80 into two
  // detections of the same class. The instance was matched whole in frames 1-9, more than 3x as
  // often as in parts, so each right part joins it: one instance, one class vote per frame (12,
  // not 14).
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.4, -0.25, 1.5}, {0.4, 0.25, 1.8}, 1}};
  Mapper mapper(panoptic_options());
  for (int i = 0; i < 12; ++i) {
    const bool split = i >= 10;
    std::vector<Labelled> labelled{{1, thing(kSofa)}};
    if (split) labelled.push_back({-1, thing(kSofa)});
    const FrameStats s = integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                                            [split](cv::Mat& index, const cv::Mat&) {
                                              cv::Mat right = index.colRange(80, index.cols);
                                              if (split) right.setTo(1, right == 0);
                                            });
    REQUIRE(s.detections == (split ? 2 : 1));
    CHECK(s.new_instances == (i == 0 ? 1 : 0));
  }
  const InstanceRecord* sofa = mapper.instances().find(1);
  REQUIRE(sofa != nullptr);
  CHECK(mapper.instances().size() == 1);
  CHECK(sofa->whole_frames == 9);
  CHECK(sofa->parted_frames == 2);
  // Each part shares its boundary with the left half: no frame saw a part lying apart, which
  // is what the piece split (below) waits for.
  CHECK(sofa->apart_part_frames == 0);
  CHECK(sofa->class_votes == std::map<int, double>{{kSofa, 12.0}});
}

TEST_CASE("segment contacts count face neighbours of two segments, across leaf borders",
          "[panoptic][split]") {
  MapSettings settings;
  settings.with_color = false;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapGrids grids = MapGrids::create(settings);
    const std::vector<LeafSet> leaves = grids.touch_leaves({{0, 0, 0}, {8, 0, 0}});
    SegmentBuffer segment(2 * 512, -1);
    LabelledMasks labelled(2 * kMaskWords, 0);
    auto show = [&](std::size_t leaf, int x, int y, int z, int s) {
      const int n = (x << 6) | (y << 3) | z;
      segment[leaf * 512 + n] = s;
      labelled[leaf * kMaskWords + (n >> 6)] |= std::uint64_t{1} << (n & 63);
    };
    // Segment 0 at (7,0,0) and (7,1,0); segment 1 at (8,0,0) (the next leaf) and (6,1,0);
    // segment 2 at (3,3,3); (6,0,0) holds segment 1 in the buffer but is not labelled.
    show(0, 7, 0, 0, 0);
    show(0, 7, 1, 0, 0);
    show(1, 0, 0, 0, 1);
    show(0, 6, 1, 0, 1);
    show(0, 3, 3, 3, 2);
    segment[(6 << 6) | 0] = 1;
    // (7,0,0)-(8,0,0) across the border, (7,1,0)-(6,1,0) inside the leaf.
    CHECK(segment_contacts(leaves, segment, labelled, {{0, 1}, {1, 0}, {0, 2}, {2, 1}}) ==
          std::vector<std::int64_t>{2, 2, 0, 0});
    CHECK(segment_contacts(leaves, segment, labelled, {}).empty());
  }
}

TEST_CASE("an id's separate 3D pieces take ids of their own; touching voxels stay one piece",
          "[panoptic][split]") {
  MapSettings settings;
  settings.with_color = false;
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapGrids grids = MapGrids::create(settings);
    auto& ids = grids.instance->tree();
    // Id 5: a 3^3 cube at the origin plus one voxel touching its corner (28 voxels, one piece by
    // 26-connectivity); a 2 x 2 x 2 block across the leaf border x = 8 (8 voxels, a second
    // piece); a lone voxel (a third piece of 1). Id 6: two lone voxels, not flagged.
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y)
        for (int z = 0; z < 3; ++z) ids.setValue({x, y, z}, 5);
    ids.setValue({3, 3, 3}, 5);
    for (int x = 7; x < 9; ++x)
      for (int y = 0; y < 2; ++y)
        for (int z = 0; z < 2; ++z) ids.setValue({x, y, z}, 5);
    ids.setValue({20, 20, 20}, 5);
    ids.setValue({-10, 0, 0}, 6);
    ids.setValue({-20, 0, 0}, 6);
    std::vector<char> of(7, 0);
    of[5] = 1;
    std::int32_t next = 100;
    const auto issue = [&next](std::int32_t) { return next++; };
    // The block holds 8 of 37 voxels (0.216): under a share of 0.25 nothing moves.
    CHECK(split_disconnected_instances(grids, of, 0.25, issue).empty());
    CHECK(next == 100);
    const std::vector<SplitPiece> moved = split_disconnected_instances(grids, of, 0.2, issue);
    REQUIRE(moved.size() == 1);
    CHECK(moved[0].from == 5);
    CHECK(moved[0].into == 100);
    CHECK(moved[0].voxels == 8);
    CHECK(moved[0].origins == openvdb::CoordBBox({0, 0, 0}, {8, 0, 0}));
    CHECK(ids.getValue({7, 1, 1}) == 100);
    CHECK(ids.getValue({8, 0, 0}) == 100);
    CHECK(ids.getValue({3, 3, 3}) == 5);
    CHECK(ids.getValue({20, 20, 20}) == 5);  // 1 voxel: under the share, stays
    CHECK(ids.getValue({-20, 0, 0}) == 6);
    CHECK_THROWS_AS(split_disconnected_instances(grids, of, 0.0, issue), std::invalid_argument);
  }
}

TEST_CASE("two chairs one merged detection gave one id are split after the last frame",
          "[panoptic][split]") {
  // run_pair's two chair-sized boxes 0.3 m apart before a wall. Frames 0-4: one detection covers
  // both (one id is born for the pair); frames 5-13: each chair is its own detection, so that id
  // is matched in parts. The votes cannot part them (the merged frames gave both chairs' voxels
  // the pair's id, and each new id of the second chair holds only what was unlabelled), so the
  // pair's id ends with two separate pieces.
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.45, -0.25, 1.5}, {-0.15, 0.25, 1.8}, 1},
                                     {Primitive::kBox, {0.15, -0.25, 1.5}, {0.45, 0.25, 1.8}, 2},
                                     {Primitive::kPlane, {0, 0, 2.1}, {0, 0, -1}, 3}};
  const Eigen::Vector3d left(-0.3, 0, 1.5), right(0.3, 0, 1.5);
  const auto run = [&](double split_share, int threads, double min_apart_share = 0.08) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    MapperOptions o = panoptic_options();
    o.split_share = split_share;
    o.split_min_apart_share = min_apart_share;
    Mapper mapper(o);
    for (int i = 0; i < 14; ++i) {
      std::vector<Labelled> labelled{{1, thing(kChair)}, {3, stuff(kWall)}};
      if (i >= 5) labelled.push_back({2, thing(kChair)});
      integrate_labelled(mapper, scene, Eigen::Matrix4d::Identity(), i, labelled,
                         [i](cv::Mat& index, const cv::Mat& ids) {
                           if (i < 5) index.setTo(0, ids == 2);
                         });
    }
    const Mapper::FinishCounts counts = mapper.finish();
    return std::make_pair(counts, std::move(mapper));
  };
  {
    const auto [counts, mapper] = run(0.0, 2);
    CHECK(counts.pieces_split == 0);
    CHECK(mapper.sample(left).instance == mapper.sample(right).instance);
  }
  const auto [counts, mapper] = run(0.2, 2);
  CHECK(counts.pieces_split == 1);
  const std::int32_t a = mapper.sample(left).instance, b = mapper.sample(right).instance;
  // Both ids carry the pair's history: frames 5-13 found the second chair as a part lying apart.
  CHECK(mapper.instances().find(a)->apart_part_frames >= 2);
  CHECK(mapper.instances().find(b)->apart_part_frames ==
        mapper.instances().find(a)->apart_part_frames);
  {
    // Those frames must also be a share of the frames that matched the id: all of them is more.
    const InstanceRecord* r = mapper.instances().find(a);
    const double share = double(r->apart_part_frames) / (r->whole_frames + r->parted_frames);
    REQUIRE(share < 1.0);
    CHECK(run(0.2, 2, share).first.pieces_split == 1);
    CHECK(run(0.2, 2, std::min(1.0, share + 0.01)).first.pieces_split == 0);
  }
  CHECK(a != 0);
  CHECK(b != 0);
  CHECK(a != b);
  CHECK(mapper.instances().class_of(a, 0.45) == kChair);
  CHECK(mapper.instances().class_of(b, 0.45) == kChair);
  // The voxel counts the split kept equal a recount from the grid (loading recounts), and one
  // thread gives the same map.
  const auto dir =
      std::filesystem::temp_directory_path() / ("pvdb_split_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  mapper.save(dir / "two.vdb");
  CHECK(Mapper::load(dir / "two.vdb").instances_json() == mapper.instances_json());
  const auto [one_counts, one] = run(0.2, 1);
  CHECK(one_counts.pieces_split == 1);
  CHECK(one.instances().to_json(0.45).dump() == mapper.instances().to_json(0.45).dump());
  one.save(dir / "one.vdb");
  pvdb::testing::require_same_grids(load_map(dir / "one.vdb").grids,
                                    load_map(dir / "two.vdb").grids);
  std::filesystem::remove_all(dir);
}
