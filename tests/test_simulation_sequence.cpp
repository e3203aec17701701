// Whole sequences: byte-identical output for a seed whatever the thread count, exact panoptic
// labels at error strength 0, a camera path that stays clear of objects, and ground truth that
// round-trips through the ScanNet readers.
#include <tbb/global_control.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "io/error.h"
#include "io/image.h"
#include "io/label_table.h"
#include "io/scannet_gt.h"
#include "simulation/camera_path.h"
#include "simulation/procedural.h"
#include "simulation/rasterizer.h"
#include "simulation/segmentation_errors.h"
#include "simulation/simulate.h"

using namespace pvdb;
using namespace pvdb::sim;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("pvdb_test_simulation_" + name);
  fs::remove_all(p);
  return p;
}

std::map<std::string, std::string> read_tree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    files[fs::relative(e.path(), root).string()] = s.str();
  }
  return files;
}

SimulationOptions small(const fs::path& out, std::uint64_t seed) {
  SimulationOptions o;
  o.out = out;
  o.seed = seed;
  o.frames = 6;
  o.width = 80;
  o.height = 60;
  return o;
}

double box_distance(const Eigen::AlignedBox3d& box, const Eigen::Vector3d& p) {
  return (p - p.cwiseMax(box.min()).cwiseMin(box.max())).norm();
}

}  // namespace

TEST_CASE("a seed gives byte-identical sequences, whatever the thread count", "[sequence]") {
  const Scene scene = generate_scene(5, SceneSize::kRoom, "sim_room_5");
  const fs::path a = scratch("a"), b = scratch("b"), c = scratch("c");
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    simulate(scene, small(a, 5));
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    simulate(generate_scene(5, SceneSize::kRoom, "sim_room_5"), small(b, 5));
  }
  simulate(generate_scene(6, SceneSize::kRoom, "sim_room_5"), small(c, 6));
  const auto fa = read_tree(a), fb = read_tree(b), fc = read_tree(c);
  CHECK(fa.size() == 6 * 7 + 4 + 5);  // 7 files per frame, 4 intrinsics, 5 scene files
  CHECK(fa.count("sim_room_5_vh_clean_2.ply") == 1);
  CHECK(fa == fb);
  CHECK(fa != fc);
  for (const fs::path& p : {a, b, c}) fs::remove_all(p);
}

TEST_CASE("the segmentation model at strength 0 gives the exact panoptic labels", "[sequence]") {
  const Scene scene = generate_scene(2, SceneSize::kRoom, "s");
  CameraPathOptions po;
  po.frames = 8;
  po.seed = 2;
  const auto poses = generate_camera_path(scene, po);
  const CategorySet categories = CategorySet::scannet20();
  std::vector<int> category;
  for (const SceneObject& o : scene.objects) category.push_back(o.category);
  bool strong_differs = false;
  for (std::size_t f = 0; f < poses.size(); ++f) {
    Camera camera;
    camera.intrinsics = {60, 60, 39.5, 29.5, 80, 60};
    camera.camera_to_world = poses[f];
    const RenderBuffers r = render_scene(scene, camera);
    cv::Mat objects(60, 80, CV_32S);
    for (int v = 0; v < 60; ++v) {
      for (int u = 0; u < 80; ++u) {
        const int face = r.face.at<int>(v, u);
        objects.at<int>(v, u) = face >= 0 ? scene.face_object[face] : -1;
      }
    }
    Rng rng(static_cast<std::uint32_t>(f));
    const PanopticImage p = predict_panoptic(objects, category, categories, 0.0, rng);
    std::map<std::uint32_t, const PanopticSegment*> by_id;
    for (const PanopticSegment& s : p.segments) by_id[s.id] = &s;
    REQUIRE(by_id.size() == p.segments.size());
    // Each thing object <-> one segment; each stuff class <-> one segment; areas match.
    std::map<int, std::set<std::uint32_t>> segments_of_key;
    std::map<std::uint32_t, std::set<int>> keys_of_segment;
    std::map<std::uint32_t, int> area;
    for (int v = 0; v < 60; ++v) {
      for (int u = 0; u < 80; ++u) {
        const int o = objects.at<int>(v, u);
        const std::uint32_t id = static_cast<std::uint32_t>(p.ids.at<int>(v, u));
        if (o < 0) {
          REQUIRE(id == 0);
          continue;
        }
        REQUIRE(id != 0);
        REQUIRE(by_id.count(id));
        const PanopticSegment& s = *by_id[id];
        REQUIRE(s.category == category[o]);
        REQUIRE(s.is_thing == categories.find(category[o])->is_thing);
        const int key = s.is_thing ? o : -category[o];
        segments_of_key[key].insert(id);
        keys_of_segment[id].insert(key);
        ++area[id];
      }
    }
    for (const auto& [key, ids] : segments_of_key) CHECK(ids.size() == 1);
    for (const auto& [id, keys] : keys_of_segment) CHECK(keys.size() == 1);
    for (const PanopticSegment& s : p.segments) CHECK(area[s.id] == s.area);
    Rng strong_rng(static_cast<std::uint32_t>(f));
    const PanopticImage q = predict_panoptic(objects, category, categories, 1.0, strong_rng);
    strong_differs = strong_differs || q.segments.size() != p.segments.size() ||
                     cv::countNonZero(q.ids != p.ids) > 0;
  }
  CHECK(strong_differs);
}

TEST_CASE("the camera path stays in free space, at hand-held height, moving smoothly",
          "[sequence]") {
  for (const SceneSize size : {SceneSize::kRoom, SceneSize::kApartment}) {
    const Scene scene = generate_scene(11, size, "s");
    CameraPathOptions po;
    po.frames = 150;
    po.seed = 11;
    const auto poses = generate_camera_path(scene, po);
    REQUIRE(poses.size() == 150);
    double worst = 1e9, longest_step = 0;
    for (std::size_t f = 0; f < poses.size(); ++f) {
      const Eigen::Vector3d c = poses[f].block<3, 1>(0, 3);
      CHECK(c.z() >= 1.4 - 1e-9);
      CHECK(c.z() <= 1.7 + 1e-9);
      bool in_room = false;
      for (const auto& room : scene.rooms)
        in_room = in_room || room.exteriorDistance(c.head<2>()) < 0.13;
      CHECK(in_room);
      // Walls are checked by depth below: the camera walks through their door openings, which
      // lie inside a wall's bounding box.
      for (const SceneObject& o : scene.objects) {
        if (o.category != 1) worst = std::min(worst, box_distance(o.bounds, c));
      }
      const Eigen::Matrix3d r = poses[f].block<3, 3>(0, 0);
      CHECK((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() < 1e-9);
      CHECK(r.determinant() == Approx(1.0));
      if (f) longest_step = std::max(longest_step, (c - poses[f - 1].block<3, 1>(0, 3)).norm());
    }
    INFO("size " << to_string(size));
    CHECK(worst >= 0.3);
    CHECK(longest_step < 0.25);
    // Nothing is ever nearer the camera than the clearance.
    for (std::size_t f = 0; f < poses.size(); f += 5) {
      Camera camera;
      camera.intrinsics = {60, 60, 39.5, 29.5, 80, 60};
      camera.camera_to_world = poses[f];
      const cv::Mat d = render_scene(scene, camera).depth;
      double lo, hi;
      cv::minMaxLoc(d, &lo, &hi, nullptr, nullptr, d > 0);
      CHECK(lo > 0.3);
    }
  }
}

TEST_CASE("the ground truth round-trips through the ScanNet readers", "[sequence]") {
  const fs::path out = scratch("gt");
  const Scene scene = generate_scene(4, SceneSize::kRoom, "sim_room_4");
  SimulationOptions o = small(out, 4);
  o.frames = 12;
  const SimulationSummary s = simulate(scene, o);
  const LabelTable table = read_label_table(out / "labels.combined.tsv");
  CHECK(table.version() == LabelTableVersion::kV2);
  CHECK(table.nyu40_of_name("office chair") == 5);
  const ScanNetScene gt = read_scannet_gt(out, "sim_room_4", table);
  REQUIRE(gt.mesh.vertices.size() == s.gt_vertices);
  REQUIRE(gt.mesh.faces.size() == s.gt_faces);
  REQUIRE(gt.mesh.labels.size() == s.gt_vertices);
  std::set<int> classes;
  for (int l : gt.mesh.labels) classes.insert(l);
  CHECK(classes.count(0) == 0);  // every simulated vertex is labelled
  CHECK(classes.count(1) == 1);
  CHECK(classes.count(2) == 1);
  CHECK(classes.size() >= 4);
  // Each frame's label and instance images agree with the GT objects: a pixel's raw id maps to
  // the nyu40 class of the object named by its instance id.
  std::map<int, int> class_of_object;
  for (const SceneObject& obj : scene.objects)
    class_of_object[static_cast<int>(&obj - scene.objects.data()) + 1] = obj.category;
  const cv::Mat label = read_label_image((out / "label-filt" / "3.png").string());
  const cv::Mat instance = read_label_image((out / "instance-filt" / "3.png").string());
  REQUIRE(label.type() == CV_16U);
  REQUIRE(instance.type() == CV_8U);
  int labelled = 0;
  for (int v = 0; v < label.rows; ++v) {
    for (int u = 0; u < label.cols; ++u) {
      const int raw = label.at<std::uint16_t>(v, u), inst = instance.at<std::uint8_t>(v, u);
      REQUIRE((raw == 0) == (inst == 0));
      if (!inst) continue;
      CHECK(table.nyu40_of_id(raw) == class_of_object[inst]);
      ++labelled;
    }
  }
  CHECK(labelled > static_cast<int>(label.total() / 2));
  fs::remove_all(out);
}

TEST_CASE("bad options and unwritable output are reported as input errors", "[sequence]") {
  CHECK_THROWS_AS(parse_scene_size("house"), InputError);
  const Scene scene = generate_scene(1, SceneSize::kRoom, "s");
  SimulationOptions o = small("/proc/pvdb_cannot_write_here", 1);
  CHECK_THROWS_AS(simulate(scene, o), InputError);
  o = small(scratch("bad"), 1);
  o.frames = 0;
  CHECK_THROWS_AS(simulate(scene, o), InputError);
}

namespace {

// The state of one object in a predicted frame: mostly void (missed), and else the category of
// the segment covering most of it and whether that segment covers under 3/4 of it (split).
std::string object_state(const PanopticImage& p, const cv::Mat& objects, int object) {
  std::map<std::uint32_t, int> pixels;
  int total = 0;
  for (int v = 0; v < objects.rows; ++v)
    for (int u = 0; u < objects.cols; ++u)
      if (objects.at<int>(v, u) == object) ++total, ++pixels[p.ids.at<int>(v, u)];
  std::uint32_t dominant = 0;
  int most = -1;
  for (const auto& [id, n] : pixels)
    if (id != 0 && n > most) dominant = id, most = n;
  if (pixels[0] * 2 > total || most < 0) return "missed";
  int category = 0;
  for (const PanopticSegment& s : p.segments)
    if (s.id == dominant) category = s.category;
  return std::to_string(category) + (most * 4 < total * 3 ? " split" : "");
}

}  // namespace

TEST_CASE("the coherent error model holds each object's errors for an episode", "[sequence]") {
  // A wall over a floor, two touching chairs and a table, the same view in every frame.
  cv::Mat objects(90, 120, CV_32S, cv::Scalar(0));
  objects.rowRange(45, 90).setTo(1);
  objects(cv::Rect(10, 30, 30, 30)).setTo(2);
  objects(cv::Rect(40, 30, 30, 30)).setTo(3);
  objects(cv::Rect(75, 40, 40, 25)).setTo(4);
  const std::vector<int> category = {1, 2, 5, 5, 7};
  const CategorySet categories = CategorySet::scannet20();
  const int frames = 40, episode = 10;
  int coherent_changes = 0, independent_changes = 0;
  long long coherent_bleed = 0, independent_bleed = 0;  // thing pixels on the wall or floor
  std::vector<std::string> last_coherent(5), last_independent(5);
  for (int f = 0; f < frames; ++f) {
    Rng a(static_cast<std::uint32_t>(f)), b(static_cast<std::uint32_t>(f));
    const PanopticImage coherent =
        predict_panoptic(objects, category, categories, 1.5, a, {episode, 7, f});
    const PanopticImage independent = predict_panoptic(objects, category, categories, 1.5, b);
    for (int o = 2; o <= 4; ++o) {
      const std::string c = object_state(coherent, objects, o);
      const std::string i = object_state(independent, objects, o);
      if (f > 0)
        coherent_changes += c != last_coherent[o], independent_changes += i != last_independent[o];
      last_coherent[o] = c, last_independent[o] = i;
    }
    for (const auto& [image, count] :
         {std::pair{&coherent, &coherent_bleed}, std::pair{&independent, &independent_bleed}}) {
      std::set<std::uint32_t> things;
      for (const PanopticSegment& s : image->segments)
        if (s.is_thing) things.insert(s.id);
      for (int v = 0; v < 90; ++v)
        for (int u = 0; u < 120; ++u)
          if (objects.at<int>(v, u) <= 1 && things.count(image->ids.at<int>(v, u))) ++*count;
    }
  }
  // Each object's state may change only where its episode ends: at most frames / episode times.
  CHECK(coherent_changes <= 3 * frames / episode);
  CHECK(independent_changes > 2 * coherent_changes);
  // Bleeding masks take wall and floor pixels beyond what boundary jitter moves.
  CHECK(coherent_bleed > 2 * independent_bleed);
}

namespace {

// Pixels of each thing segment of `image` inside `region` (a CV_8U mask), by segment id.
std::map<std::uint32_t, int> thing_pixels_in(const PanopticImage& image, const cv::Mat& region) {
  std::map<std::uint32_t, bool> thing;
  for (const PanopticSegment& s : image.segments) thing[s.id] = s.is_thing;
  std::map<std::uint32_t, int> pixels;
  for (int v = 0; v < region.rows; ++v)
    for (int u = 0; u < region.cols; ++u) {
      const auto id = static_cast<std::uint32_t>(image.ids.at<int>(v, u));
      if (region.at<std::uint8_t>(v, u) && id != 0 && thing[id]) ++pixels[id];
    }
  return pixels;
}

// The segment with most pixels in `pixels` (0 when empty).
std::uint32_t dominant_segment(const std::map<std::uint32_t, int>& pixels) {
  std::uint32_t id = 0;
  int most = 0;
  for (const auto& [segment, n] : pixels)
    if (n > most) most = n, id = segment;
  return id;
}

int thing_area(const PanopticImage& image) {
  int area = 0;
  for (const PanopticSegment& s : image.segments)
    if (s.is_thing) area += s.area;
  return area;
}

}  // namespace

TEST_CASE("the detector's errors: clutter detected at its rate, masks truncated, borders shifted",
          "[sequence]") {
  const CategorySet categories = CategorySet::scannet20();
  const int frames = 400;
  const double strength = 1.0;
  auto run = [&](const cv::Mat& objects, const std::vector<int>& category, int f, bool detector) {
    Rng rng(static_cast<std::uint32_t>(f));
    return predict_panoptic(objects, category, categories, strength, rng, {0, 3, f, detector});
  };
  SECTION("clutter: a void object of 900 pixels is a thing in 0.3 x (1 - p_miss) of the frames") {
    // A wall, a 30 x 30 box (nyu40 29, void in the 20 classes) and a 5 x 5 one (below 0.2 %).
    cv::Mat objects(120, 160, CV_32S, cv::Scalar(0));
    objects(cv::Rect(40, 40, 30, 30)).setTo(1);
    objects(cv::Rect(120, 20, 5, 5)).setTo(2);
    const std::vector<int> category = {1, 29, 29};
    int detected = 0;
    std::map<int, int> classes;  // frames detected as each class
    for (int f = 0; f < frames; ++f) {
      for (const bool detector : {false, true}) {
        const PanopticImage p = run(objects, category, f, detector);
        const auto box = thing_pixels_in(p, objects == 1);
        const auto tiny = thing_pixels_in(p, objects == 2);
        CHECK(tiny.size() <= static_cast<std::size_t>(!box.empty()));  // only the box's bleed
        if (!detector) {
          CHECK(box.empty());
          continue;
        }
        const std::uint32_t id = dominant_segment(box);
        if (id == 0 || box.at(id) < 450) continue;  // half the box at least (truncation keeps 50 %)
        ++detected;
        for (const PanopticSegment& s : p.segments)
          if (s.id == id) ++classes[s.category];
      }
    }
    // p_miss = 0.05 + 0.6 exp(-900 / 76.8) = 0.05: expected 0.285 x 400 = 114, sd 9.
    CHECK(detected > 80);
    CHECK(detected < 150);
    // One thing class, but for the class swaps (p = 0.12 s) every thing segment may take.
    int most_class = 0;
    for (const auto& [c, n] : classes) most_class = std::max(most_class, n);
    CHECK(most_class >= 0.75 * detected);
  }
  SECTION("truncation: 0.25 x (1 - p_miss) of the frames keep 45-80 % of a thing's area") {
    cv::Mat objects(120, 160, CV_32S, cv::Scalar(0));
    objects(cv::Rect(50, 30, 60, 60)).setTo(1);
    const std::vector<int> category = {1, 3};  // wall, cabinet
    int truncated[2] = {0, 0};
    for (int f = 0; f < frames; ++f)
      for (const bool detector : {false, true}) {
        const double kept = thing_area(run(objects, category, f, detector)) / 3600.0;
        truncated[detector] += kept > 0.45 && kept < 0.8;
      }
    CHECK(truncated[0] == 0);
    // Expected 0.25 x 0.95 x 400 = 95, sd 8.5.
    CHECK(truncated[1] > 65);
    CHECK(truncated[1] < 125);
  }
  SECTION(
      "borders: of two touching cabinets, one takes a strip of the other in 0.3 of the frames") {
    cv::Mat objects(120, 160, CV_32S, cv::Scalar(0));
    objects(cv::Rect(40, 30, 40, 60)).setTo(1);
    objects(cv::Rect(80, 30, 40, 60)).setTo(2);
    const std::vector<int> category = {1, 3, 3};
    int pairs[2] = {0, 0}, shifted[2] = {0, 0};
    for (int f = 0; f < frames; ++f)
      for (const bool detector : {false, true}) {
        const PanopticImage p = run(objects, category, f, detector);
        const auto left = thing_pixels_in(p, objects == 1);
        const auto right = thing_pixels_in(p, objects == 2);
        const std::uint32_t l = dominant_segment(left), r = dominant_segment(right);
        // Missed (a split half of the other stands in with a few jittered pixels) or merged: no
        // border between two segments.
        if (l == 0 || r == 0 || l == r || left.at(l) < 600 || right.at(r) < 600) continue;
        ++pairs[detector];
        // A 16-pixel strip of a 40-pixel-wide object: the taker's segment covers >= 20 % of the
        // other object, the boundary jitter of 4 pixels much less.
        shifted[detector] +=
            (right.count(l) && right.at(l) >= 480) || (left.count(r) && left.at(r) >= 480);
      }
    CHECK(shifted[0] == 0);
    REQUIRE(pairs[1] > 100);
    const double rate = static_cast<double>(shifted[1]) / pairs[1];
    // 0.3, less the frames where a truncation cut away the taker's or the giver's border side
    // (p = 0.25 each, about half of them on that side): about 0.24; sd 0.03 over 200 pairs.
    CHECK(rate > 0.15);
    CHECK(rate < 0.35);
  }
}

TEST_CASE(
    "one kind of segmentation error at a time: only that kind is made and drawn as in the mix",
    "[sequence]") {
  const CategorySet categories = CategorySet::scannet20();
  // A wall; two touching chairs (a pair that may merge); a table of 15 % of the image (large
  // enough to split); a small sofa (often missed).
  cv::Mat objects(120, 160, CV_32S, cv::Scalar(0));
  objects(cv::Rect(10, 60, 30, 40)).setTo(1);
  objects(cv::Rect(40, 60, 30, 40)).setTo(2);
  objects(cv::Rect(80, 20, 60, 48)).setTo(3);
  objects(cv::Rect(120, 90, 12, 12)).setTo(4);
  const std::vector<int> category = {1, 5, 5, 7, 6};
  const int frames = 300;
  // Per frame and thing object: the segments on its pixels and their classes, and whether a
  // segment reaches beyond it.
  struct Seen {
    int segments = 0, pixels = 0, exact_class = 0;
    bool beyond = false;
  };
  auto seen = [&](unsigned kinds, int f) {
    Rng rng(static_cast<std::uint32_t>(f));
    const PanopticImage p =
        predict_panoptic(objects, category, categories, 1.5, rng, {0, 7, f, false, kinds});
    std::map<std::uint32_t, const PanopticSegment*> by_id;
    for (const PanopticSegment& s : p.segments) by_id[s.id] = &s;
    std::map<std::uint32_t, std::set<int>> objects_of;
    std::vector<std::set<std::uint32_t>> segments_of(category.size());
    std::vector<Seen> out(category.size());
    for (int v = 0; v < objects.rows; ++v)
      for (int u = 0; u < objects.cols; ++u) {
        const auto id = static_cast<std::uint32_t>(p.ids.at<int>(v, u));
        const int o = objects.at<int>(v, u);
        if (id == 0 || !by_id[id]->is_thing) continue;
        objects_of[id].insert(o);
        segments_of[o].insert(id);
        ++out[o].pixels;
        out[o].exact_class += by_id[id]->category == category[o];
      }
    for (std::size_t o = 1; o < category.size(); ++o) {
      out[o].segments = static_cast<int>(segments_of[o].size());
      for (const std::uint32_t id : segments_of[o]) out[o].beyond |= objects_of[id].size() > 1;
    }
    return out;
  };
  const std::vector<int> area = {0, 1200, 1200, 2880, 144};
  int splits = 0, merges = 0, misses = 0, swaps = 0, same_misses = 0;
  for (int f = 0; f < frames; ++f) {
    INFO("frame " << f);
    for (int o = 1; o <= 4; ++o) {
      // No kind: the exact labelling.
      const Seen none = seen(0, f)[o];
      CHECK((none.segments == 1 && none.pixels == area[o] && none.exact_class == area[o] &&
             !none.beyond));
    }
    const std::vector<Seen> split = seen(sim::kSplitErrors, f), merge = seen(sim::kMergeErrors, f),
                            miss = seen(sim::kMissErrors, f), swap = seen(sim::kClassErrors, f),
                            mix = seen(sim::kMissErrors | sim::kClassErrors | sim::kSplitErrors, f);
    for (int o = 1; o <= 4; ++o) {
      // Split only: every object whole, its class exact, in one or two segments of its own.
      CHECK((split[o].pixels == area[o] && split[o].exact_class == area[o] && !split[o].beyond));
      splits += split[o].segments == 2;
      // Merge only: every object whole and exact; a segment may span the chairs, nothing else.
      CHECK((merge[o].pixels == area[o] && merge[o].exact_class == area[o] &&
             merge[o].segments == 1));
      if (o == 1) merges += merge[o].beyond;
      CHECK((!merge[o].beyond || o <= 2));
      // Miss only: each object whole and exact, or gone.
      CHECK((miss[o].pixels == 0 || (miss[o].pixels == area[o] && miss[o].exact_class == area[o] &&
                                     miss[o].segments == 1 && !miss[o].beyond)));
      misses += miss[o].pixels == 0;
      // Class only: each object whole in one segment of its own; the class may change.
      CHECK((swap[o].pixels == area[o] && swap[o].segments == 1 && !swap[o].beyond));
      swaps += swap[o].exact_class == 0;
      // Mixed with classes and splits, the same objects are missed.
      same_misses += (mix[o].pixels == 0) == (miss[o].pixels == 0);
    }
  }
  CHECK(splits > 0);
  CHECK(merges > 0);
  CHECK(misses > 0);
  CHECK(swaps > 0);
  CHECK(same_misses == 4 * frames);
  CHECK(sim::parse_error_kinds("split,miss") == (sim::kSplitErrors | sim::kMissErrors));
  CHECK(sim::parse_error_kinds("all") == sim::kAllErrors);
  CHECK_THROWS_WITH(sim::parse_error_kinds("split,typo"),
                    Catch::StartsWith("unknown error kind 'typo'"));
}

TEST_CASE("a missed thing takes the stuff around it with --seg-missed-stuff, else stays void",
          "[sequence]") {
  const CategorySet categories = CategorySet::scannet20();
  // A small sofa (often missed) on a wall, a chair beside it on the floor: the wall covers rows
  // 0-79, the floor 80-119.
  cv::Mat objects(120, 160, CV_32S, cv::Scalar(0));
  objects.rowRange(80, 120).setTo(3);
  objects(cv::Rect(40, 30, 12, 12)).setTo(1);
  objects(cv::Rect(100, 70, 30, 40)).setTo(2);
  const std::vector<int> category = {1, 6, 5, 2};  // wall, sofa, chair, floor
  int filled = 0, voided = 0;
  for (int f = 0; f < 200; ++f) {
    INFO("frame " << f);
    // Misses only, so a missed object's pixels show what the fill did.
    auto predict = [&](double missed_stuff) {
      Rng rng(static_cast<std::uint32_t>(f));
      const ErrorCoherence c{0, 7, f, false, sim::kMissErrors, missed_stuff};
      return predict_panoptic(objects, category, categories, 1.5, rng, c);
    };
    const PanopticImage none = predict(0.0), all = predict(1.0), half = predict(0.5);
    auto segment_at = [](const PanopticImage& p, int v, int u) -> const PanopticSegment* {
      const auto id = static_cast<std::uint32_t>(p.ids.at<int>(v, u));
      for (const PanopticSegment& s : p.segments)
        if (s.id == id) return &s;
      return nullptr;
    };
    // The sofa's centre pixel: a sofa in all three, or missed in all three (the fill draws
    // from a stream of its own).
    const PanopticSegment* kept = segment_at(none, 36, 46);
    if (kept) {
      CHECK(kept->category == 6);
      CHECK(segment_at(all, 36, 46)->category == 6);
      REQUIRE(segment_at(half, 36, 46) != nullptr);
      CHECK(segment_at(half, 36, 46)->category == 6);
      continue;
    }
    // Missed: void without the fill, the wall's own segment with it (not the floor's).
    const PanopticSegment* wall = segment_at(all, 10, 10);
    REQUIRE(wall != nullptr);
    const PanopticSegment* in = segment_at(all, 36, 46);
    REQUIRE(in != nullptr);
    CHECK(in->id == wall->id);
    CHECK(!in->is_thing);
    CHECK(in->category == 1);
    const PanopticSegment* maybe = segment_at(half, 36, 46);
    CHECK((maybe == nullptr || maybe->category == 1));
    (maybe ? filled : voided)++;
  }
  // p = 0.5: both outcomes occur.
  CHECK(filled > 0);
  CHECK(voided > 0);
}
