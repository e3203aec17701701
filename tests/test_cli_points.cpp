// `panopticvdb reconstruct` on point-cloud sequences: a generated points/ + pose/ sequence with
// per-point labels (instances, checkpoint and resume), a generated KITTI layout (NaN pose
// skipped, frame selection), the errors of mismatched options, and the real KITTI scan.
#include <array>
#include <catch2/catch.hpp>
#include <cstring>
#include <nlohmann/json.hpp>

#include "fixtures.h"
#include "grids/map_file.h"
#include "io/ply.h"
#include "map_compare.h"
#include "point_scenes.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

const Box kRoom{{-4.0, -3.2, -1.5}, {4.3, 3.0, 2.1}, 13, 0};  // building
const Box kCar{{1.5, -1.0, -1.5}, {3.0, 0.2, -0.2}, 1, 0};

Eigen::Vector3d origin_of(int n) { return {0.3 * n - 0.4, 0.2 * n - 0.3, 0.1}; }

// Scan n of the room with the car, in the sensor frame (axes as the world's), as a binary PLY
// with label and instance (the car's id changes per scan, as a network's output would).
void write_scan(const fs::path& dir, int n) {
  Box car = kCar;
  car.instance = 10 + 7 * n;
  const Scan scan = scan_scene(kRoom, {car}, origin_of(n), 1.0, 45);
  std::string ply = "ply\nformat binary_little_endian 1.0\nelement vertex " +
                    std::to_string(scan.world.size()) +
                    "\nproperty float x\nproperty float y\nproperty float z\nproperty int label\n"
                    "property int instance\nend_header\n";
  for (std::size_t i = 0; i < scan.world.size(); ++i) {
    const Eigen::Vector3f p = (scan.world[i] - origin_of(n)).cast<float>();
    ply.append(reinterpret_cast<const char*>(p.data()), 12);
    const std::int32_t label = scan.category[i], instance = scan.instance[i];
    ply.append(reinterpret_cast<const char*>(&label), 4);
    ply.append(reinterpret_cast<const char*>(&instance), 4);
  }
  write_text(dir / "points" / (std::to_string(n) + ".ply"), ply);
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose.topRightCorner<3, 1>() = origin_of(n);
  write_text(dir / "pose" / (std::to_string(n) + ".txt"), matrix_text(pose));
}

const fs::path& point_sequence() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("cli_points_seq");
    for (int n = 0; n < 5; ++n) write_scan(d, n);
    return d;
  }();
  return dir;
}

const std::string kMapping = "--voxel-size 0.1 --truncation 0.3 --segmentation points";
const std::string kOptions = kMapping + " --threads 2";

CommandResult reconstruct(const fs::path& seq, const fs::path& out, const std::string& extra) {
  return cli("reconstruct --sequence " + q(seq) + " --out " + q(out) + " " + extra, out / "log");
}

}  // namespace

TEST_CASE("reconstruct: a labelled point-cloud sequence gives one car and the building") {
  const fs::path out = fresh_dir("cli_points_run");
  const CommandResult r = reconstruct(point_sequence(), out, kOptions);
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.err.empty());
  const json report = read_json(out / "report.json");
  CHECK(report["layout"] == "points");
  CHECK(report["frames"]["integrated"] == 5);
  CHECK(report["points"]["non_finite_dropped"] == 0);
  CHECK(report["points"]["max_range"] == 0);
  CHECK(report["mesh"]["vertices"].get<int>() > 5000);
  REQUIRE(report["per_frame"].size() == 5);
  CHECK(report["per_frame"][0]["new_ids"] == 1);
  for (int f = 1; f < 5; ++f) CHECK(report["per_frame"][f]["matches"] == 1);
  const json instances = read_json(out / "instances.json");
  int cars = 0, buildings = 0;
  for (const auto& i : instances["instances"]) {
    if (i["class"] == 1 && i["thing"] == true) ++cars;
    if (i["class"] == 13 && i["thing"] == false) ++buildings;
  }
  CHECK(cars == 1);
  CHECK(buildings == 1);
  CHECK(instances["instances"].size() == 2);
  const Mesh mesh = read_ply(out / "mesh.ply");
  const auto car_vertices = std::count(mesh.labels.begin(), mesh.labels.end(), 1);
  CHECK(car_vertices > 100);
}

// Scan 0's points in world coordinates as labelled GT (label = category, instance as given),
// the car's points cycling through `car_parts` instance ids.
fs::path write_point_gt(const fs::path& path, int car_parts) {
  Box car = kCar;
  car.instance = 1;
  const Scan scan = scan_scene(kRoom, {car}, origin_of(0), 1.0, 45);
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex " + std::to_string(scan.world.size()) +
      "\nproperty double x\nproperty double y\nproperty double z\nproperty int label\n"
      "property int instance\nend_header\n";
  int car_points = 0;
  for (std::size_t i = 0; i < scan.world.size(); ++i) {
    const int instance = scan.instance[i] == 1 ? 1 + car_points++ % car_parts : 0;
    const Eigen::Vector3d& p = scan.world[i];
    ply += std::to_string(p.x()) + " " + std::to_string(p.y()) + " " + std::to_string(p.z()) + " " +
           std::to_string(scan.category[i]) + " " + std::to_string(instance) + "\n";
  }
  write_text(path, ply);
  return path;
}

TEST_CASE("evaluate --gt-points: PQ on labelled GT points, the map's labels moved onto them") {
  const fs::path out = fresh_dir("cli_points_eval");
  REQUIRE(reconstruct(point_sequence(), out, kOptions).exit_code == 0);
  const auto evaluate = [&](const fs::path& gt, const std::string& name) {
    return cli("evaluate --gt-points " + q(gt) + " --prediction " + q(out / "map.vdb") +
                   " --json " + q(out / (name + ".json")),
               out / ("log_" + name));
  };
  // Exact GT: the car and the building are each one true positive (SemanticKITTI ids 1 and 13).
  CommandResult r = evaluate(write_point_gt(out / "gt.ply", 1), "exact");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.out, Catch::StartsWith("Panoptic quality (points: things of 50+ points"));
  json pq = read_json(out / "exact.json");
  const auto counts = [](const json& report, int id) {
    for (const auto& c : report["classes"])
      if (c["id"] == id) return std::array<int, 3>{c["TP"], c["FP"], c["FN"]};
    return std::array<int, 3>{-1, -1, -1};
  };
  CHECK(counts(pq, 1) == std::array<int, 3>{1, 0, 0});
  CHECK(counts(pq, 13) == std::array<int, 3>{1, 0, 0});
  CHECK(pq["things"]["SQ"].get<double>() > 80);
  CHECK(pq["stuff"]["SQ"].get<double>() > 90);
  CHECK(pq["max_distance"] == 0.1);
  // The GT car in three interleaved instances: each overlaps the one predicted car by about a
  // third, so no match: three false negatives and one false positive.
  r = evaluate(write_point_gt(out / "gt_split.ply", 3), "split");
  REQUIRE(r.exit_code == 0);
  pq = read_json(out / "split.json");
  CHECK(counts(pq, 1) == std::array<int, 3>{0, 1, 3});
  CHECK(counts(pq, 13) == std::array<int, 3>{1, 0, 0});
  CHECK(pq["things"]["PQ"] == 0.0);
  // ScanNet-only options do not mix with --gt-points, and the GT file must exist.
  r = cli(
      "evaluate --gt-points " + q(out / "gt.ply") + " --scene s --prediction " + q(out / "map.vdb"),
      out / "log_mixed");
  CHECK(r.exit_code != 0);
  CHECK(r.err.find("--gt-points excludes --scene") != std::string::npos);
  r = evaluate(out / "missing.ply", "missing");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find((out / "missing.ply").string()) != std::string::npos);
}

TEST_CASE("reconstruct: a point-cloud run that failed after a checkpoint resumes to the same map") {
  const fs::path full = fresh_dir("cli_points_full");
  REQUIRE(reconstruct(point_sequence(), full, kOptions).exit_code == 0);
  // Scan 3 is broken: the run checkpoints after scan 2 (position 2), then fails on it.
  const fs::path seq = fresh_dir("cli_points_broken");
  fs::copy(point_sequence(), seq, fs::copy_options::recursive);
  const fs::path scan3 = seq / "points" / "3.ply", kept = seq / "kept_3.ply";
  fs::rename(scan3, kept);
  write_text(scan3, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n");
  const fs::path out = fresh_dir("cli_points_resumed");
  CommandResult r = reconstruct(seq, out, kOptions + " --checkpoint-every 3");
  CHECK(r.exit_code == 1);
  CHECK(r.err == "error: " + scan3.string() +
                     ": truncated ascii data in element 'vertex' row 1 of 2, property 'x'\n");
  REQUIRE(fs::exists(out / "checkpoint" / "checkpoint.json"));
  CHECK(read_json(out / "checkpoint" / "checkpoint.json")["next_position"] == 3);
  fs::remove(scan3);
  fs::rename(kept, scan3);
  // Options must match; then the run continues from scan 3.
  r = reconstruct(seq, out, kOptions + " --resume --weighting linear");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find("options differ from the interrupted run's: --weighting (\"constant\" in the "
                   "checkpoint, \"linear\" now)") != std::string::npos);
  r = reconstruct(seq, out, kMapping + " --resume --threads 1");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const json report = read_json(out / "report.json");
  CHECK(report["resumed_at_position"] == 3);
  CHECK(report["frames"]["integrated"] == 5);
  require_same_grids(load_map(full / "map.vdb").grids, load_map(out / "map.vdb").grids);
  CHECK(read_text(full / "instances.json") == read_text(out / "instances.json"));
  CHECK(read_text(full / "mesh.ply") == read_text(out / "mesh.ply"));
}

TEST_CASE("reconstruct: option errors on point-cloud sequences are one line") {
  const fs::path out = fresh_dir("cli_points_errors");
  CommandResult r = reconstruct(point_sequence(), out, "--segmentation panoptic");
  CHECK(r.exit_code == 1);
  CHECK(r.err ==
        "error: --segmentation: a point-cloud sequence takes none or points, not 'panoptic'\n");
  const fs::path unlabelled = fresh_dir("cli_points_unlabelled");
  write_text(unlabelled / "points" / "0.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n1 2 3\n");
  write_text(unlabelled / "pose" / "0.txt", matrix_text(Eigen::Matrix4d::Identity()));
  r = reconstruct(unlabelled, out, "--segmentation points");
  CHECK(r.exit_code == 1);
  CHECK(r.err == "error: " + unlabelled.string() +
                     ": --segmentation points needs per-point labels (a labels/ folder, or a "
                     "'label' property in the PLY scans)\n");
  r = reconstruct(point_sequence(), out, "--max-range 1 --min-range 2");
  CHECK(r.exit_code == 1);
  CHECK(r.err == "error: --max-range: must exceed --min-range (or be 0 for no limit)\n");
}

TEST_CASE("reconstruct: a KITTI layout with labels, a NaN pose skipped, every 2nd scan") {
  const fs::path seq = fresh_dir("cli_kitti_seq");
  // Tr swaps axes (velodyne x forward = camera z); poses in the camera frame.
  Eigen::Matrix4d tr;
  tr << 0, -1, 0, 0, 0, 0, -1, 0, 1, 0, 0, 0, 0, 0, 0, 1;
  write_text(
      seq / "calib.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: " + [&] {
        std::string t;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 4; ++c) t += std::to_string(tr(r, c)) + " ";
        return t;
      }() + "\n");
  std::string poses;
  for (int n = 0; n < 5; ++n) {
    // Sensor n at origin_of(n) in the velodyne world: camera pose = Tr * S * Tr^-1.
    Eigen::Matrix4d s = Eigen::Matrix4d::Identity();
    s.topRightCorner<3, 1>() = origin_of(n);
    const Eigen::Matrix4d cam = tr * s * tr.inverse();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        poses += (n == 2 && r == 0 && c == 0 ? "nan" : std::to_string(cam(r, c))) + " ";
    poses += "\n";
    Box car = kCar;
    car.instance = 3 + n;
    const Scan scan = scan_scene(kRoom, {car}, origin_of(n), 1.0, 45);
    std::string bin, labels;
    for (std::size_t i = 0; i < scan.world.size(); ++i) {
      const Eigen::Vector3f p = (scan.world[i] - origin_of(n)).cast<float>();
      const float xyzr[4] = {p.x(), p.y(), p.z(), 0.5f};
      bin.append(reinterpret_cast<const char*>(xyzr), 16);
      // SemanticKITTI raw ids: car 10, building 50.
      const std::uint32_t label = (scan.category[i] == 1 ? 10u : 50u) |
                                  (static_cast<std::uint32_t>(scan.instance[i]) << 16);
      labels.append(reinterpret_cast<const char*>(&label), 4);
    }
    char name[32];
    std::snprintf(name, sizeof name, "%06d", n);
    write_text(seq / "velodyne" / (std::string(name) + ".bin"), bin);
    write_text(seq / "labels" / (std::string(name) + ".label"), labels);
  }
  write_text(seq / "poses.txt", poses);
  const fs::path out = fresh_dir("cli_kitti_run");
  const CommandResult r =
      reconstruct(seq, out, kOptions + " --frame-step 2 --min-range 0.5 --max-range 20");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.err ==
        "warning: " + (seq / "poses.txt").string() + " line 3: non-finite pose, frame skipped\n");
  const json report = read_json(out / "report.json");
  CHECK(report["layout"] == "kitti");
  CHECK(report["frames"]["selected"] == 3);  // scans 0, 2, 4
  CHECK(report["frames"]["integrated"] == 2);
  CHECK(report["frames"]["skipped_pose"] == 1);
  CHECK(report["points"]["min_range"] == 0.5);
  const json instances = read_json(out / "instances.json");
  int cars = 0, buildings = 0;
  for (const auto& i : instances["instances"]) {
    cars += i["class"] == 1;        // SemanticKITTI train id of car
    buildings += i["class"] == 13;  // ... of building
  }
  CHECK(cars == 1);
  CHECK(buildings == 1);
  // The map is in the velodyne world: the car's -x face (x = 1.5) is where the scans saw it.
  const Mesh mesh = read_ply(out / "mesh.ply");
  std::size_t on_face = 0, car = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (mesh.labels[i] != 1) continue;
    ++car;
    const auto& v = mesh.vertices[i];
    if (std::abs(v.x() - 1.5f) < 0.05f && v.y() > -1.0f && v.y() < 0.2f) ++on_face;
  }
  CHECK(car > 100);
  CHECK(on_face > car / 4);
}

TEST_CASE("reconstruct: the real KITTI scan at vdbfusion's settings") {
  const fs::path seq = fs::path(PVDB_SHARED_DATA) / "kitti-scan-000003";
  if (!fs::exists(seq)) {
    WARN("skipped: " << seq.string() << " is absent (shared data not available)");
    return;
  }
  const fs::path out = fresh_dir("cli_kitti_real");
  const CommandResult r = reconstruct(seq, out, "--voxel-size 0.1 --truncation 0.3");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.err.empty());
  const json report = read_json(out / "report.json");
  CHECK(report["layout"] == "kitti");
  CHECK(report["frames"]["integrated"] == 1);
  CHECK(report["points"]["max_range"] == 70.0);
  CHECK(report["points"]["out_of_range_dropped"].get<int>() > 0);
  CHECK(report["points"]["out_of_range_dropped"].get<int>() < 1500);
  CHECK(report["mesh"]["vertices"].get<int>() > 10000);
  CHECK_FALSE(fs::exists(out / "instances.json"));
  const auto& t = report["timings_ms_per_frame"];
  WARN("KITTI 000003 through the CLI: read " << t["read"] << " ms, band " << t["band"]
                                             << " ms, integrate " << t["integrate"] << " ms, mesh "
                                             << report["mesh_ms"] << " ms");
}
