// `panopticvdb reconstruct`, `mesh` and `info` end to end on a generated box room with two
// spheres (exact depth), and the bad-input matrix through the command line: exit codes and the
// one-line messages.
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "fixtures.h"
#include "io/ply.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

// The 10-frame room with COCO panoptic files, generated once per test run.
const fs::path& room() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("cli_room");
    write_room_sequence(d, 10, 160, 120, true);
    return d;
  }();
  return dir;
}

// A private copy of the room (3 frames unless told) to break.
fs::path room_copy(const std::string& name, int frames = 3) {
  const fs::path d = fresh_dir(name);
  write_room_sequence(d, frames, 160, 120, false);
  return d;
}

// One reconstruction of the room into `name`, run once and shared by the tests that read it.
struct Run {
  fs::path out;
  CommandResult result;
};
const Run& room_run(const std::string& name, const std::string& extra = "") {
  static std::map<std::string, Run> runs;
  auto it = runs.find(name);
  if (it == runs.end()) {
    const fs::path out = fresh_dir(name);
    Run r{out, cli("reconstruct --sequence " + q(room()) + " --out " + q(out) + " " + extra,
                   out / "log")};
    it = runs.emplace(name, r).first;
  }
  return it->second;
}

// Both runs succeeded with byte-identical mesh.ply and map.vdb.
void check_same_outputs(const Run& a, const Run& b) {
  REQUIRE(a.result.exit_code == 0);
  REQUIRE(b.result.exit_code == 0);
  CHECK(read_text(a.out / "mesh.ply") == read_text(b.out / "mesh.ply"));
  CHECK(read_text(a.out / "map.vdb") == read_text(b.out / "map.vdb"));
}

// Unsigned distance from p to the nearest surface of the room scene.
double scene_distance(const Eigen::Vector3d& p) {
  double best = 1e9;
  for (const Primitive& s : room_scene()) {
    if (s.kind == Primitive::kSphere) {
      best = std::min(best, std::abs((p - s.a).norm() - s.b.x()));
    } else {
      for (int i = 0; i < 3; ++i)
        best = std::min({best, std::abs(p[i] - s.a[i]), std::abs(p[i] - s.b[i])});
    }
  }
  return best;
}

// Which primitive of the room a point lies on (1 room, 2 and 3 the spheres).
int nearest_primitive(const Eigen::Vector3d& p) {
  int id = 1;
  double best = 1e9;
  for (const Primitive& s : room_scene()) {
    double d = 1e9;
    if (s.kind == Primitive::kSphere) {
      d = std::abs((p - s.a).norm() - s.b.x());
    } else {
      for (int i = 0; i < 3; ++i)
        d = std::min({d, std::abs(p[i] - s.a[i]), std::abs(p[i] - s.b[i])});
    }
    if (d < best) best = d, id = s.id;
  }
  return id;
}

}  // namespace

TEST_CASE("reconstruct: map.vdb, mesh.ply and report.json of a generated room") {
  const Run& run = room_run("cli_out_basic");
  INFO(run.result.err);
  REQUIRE(run.result.exit_code == 0);
  CHECK_THAT(run.result.out, Catch::StartsWith("10 frames integrated (0 skipped)"));
  REQUIRE(fs::exists(run.out / "map.vdb"));
  REQUIRE(fs::exists(run.out / "mesh.ply"));
  REQUIRE(fs::exists(run.out / "report.json"));
  CHECK_FALSE(fs::exists(run.out / "instances.json"));  // only with a segmentation

  const json report = read_json(run.out / "report.json");
  CHECK(report["layout"] == "scannet");
  CHECK(report["frames"]["in_sequence"] == 10);
  CHECK(report["frames"]["integrated"] == 10);
  CHECK(report["frames"]["skipped_pose"] == 0);
  CHECK(report["frames"]["skipped_bad_input"] == 0);
  CHECK(report["options"]["voxel_size"] == 0.05);
  const std::size_t observed = report["map"]["observed_voxels"], leaves = report["map"]["leaves"];
  // Each frame sees about 5-10 m^2 of wall, floor and spheres (58 x 45 degree view, 2-3 m away);
  // the band is +-0.15 m, 6 voxels deep at 400 voxels per m^2 and voxel layer.
  CHECK(observed > 8000);
  CHECK(observed < 40000);
  CHECK(leaves * 512 >= observed);
  CHECK(report["map"]["memory_bytes"].get<double>() > 0);
  for (const char* stage : {"read", "preprocess", "band", "integrate", "associate", "vote"}) {
    INFO(stage);
    REQUIRE(report["timings_ms_per_frame"].contains(stage));
    CHECK(report["timings_ms_per_frame"][stage].get<double>() >= 0);
  }
  CHECK(report["timings_ms_per_frame"]["integrate"].get<double>() > 0);
  CHECK(report["mesh_ms"].get<double>() > 0);

  // The mesh lies on the analytic surfaces and carries their colours.
  const Mesh mesh = read_ply(run.out / "mesh.ply");
  REQUIRE(mesh.vertices.size() == report["mesh"]["vertices"].get<std::size_t>());
  REQUIRE(mesh.vertices.size() > 1000);
  REQUIRE(mesh.colors.size() == mesh.vertices.size());
  double sum2 = 0, worst = 0;
  int red = 0, on_red = 0, green = 0, on_green = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3d p = mesh.vertices[i].cast<double>();
    const double d = scene_distance(p);
    sum2 += d * d;
    worst = std::max(worst, d);
    const auto& c = mesh.colors[i];
    const int id = nearest_primitive(p);
    if (id == 2) ++on_red, red += c[0] > 150 && c[1] < 90;
    if (id == 3) ++on_green, green += c[1] > 150 && c[0] < 90;
  }
  const double rms = std::sqrt(sum2 / mesh.vertices.size());
  CHECK(rms < 0.2 * 0.05);
  CHECK(worst < 0.05);
  REQUIRE(on_red > 50);
  REQUIRE(on_green > 50);
  CHECK(red > 0.8 * on_red);  // edges blend with the wall behind
  CHECK(green > 0.8 * on_green);
}

TEST_CASE(
    "reconstruct: --threads 1 and --threads 2 give byte-identical meshes and maps (the .vdb too)") {
  const Run& one = room_run("cli_out_t1", "--threads 1");
  const Run& two = room_run("cli_out_t2", "--threads 2");
  check_same_outputs(one, two);
  const json a = read_json(one.out / "report.json"), b = read_json(two.out / "report.json");
  CHECK(a["map"]["observed_voxels"] == b["map"]["observed_voxels"]);
  CHECK(a["map"]["leaves"] == b["map"]["leaves"]);
  CHECK(read_text(one.out / "mesh.ply") == read_text(room_run("cli_out_basic").out / "mesh.ply"));
}

TEST_CASE("reconstruct --preload: every frame read first, the same map and mesh as the pipeline") {
  const Run& preloaded = room_run("cli_out_preload", "--threads 2 --preload");
  const Run& pipelined = room_run("cli_out_t2", "--threads 2");
  check_same_outputs(preloaded, pipelined);
  const json report = read_json(preloaded.out / "report.json");
  CHECK(report["preloaded"] == true);
  CHECK(read_json(pipelined.out / "report.json")["preloaded"] == false);
  CHECK(report["frames"]["integrated"] == 10);
}

TEST_CASE("mesh and info commands on a saved map") {
  const Run& run = room_run("cli_out_basic");
  REQUIRE(run.result.exit_code == 0);
  const fs::path again = run.out / "again.ply";
  const CommandResult m =
      cli("mesh " + q(run.out / "map.vdb") + " " + q(again), run.out / "log_mesh");
  INFO(m.err);
  REQUIRE(m.exit_code == 0);
  const json report = read_json(run.out / "report.json");
  CHECK_THAT(m.out,
             Catch::StartsWith(std::to_string(report["mesh"]["vertices"].get<std::size_t>()) +
                               " vertices, "));
  // The map round trip is exact: the reloaded map meshes to the same bytes.
  CHECK(read_text(again) == read_text(run.out / "mesh.ply"));

  const CommandResult i = cli("info " + q(run.out / "map.vdb"), run.out / "log_info");
  INFO(i.err);
  REQUIRE(i.exit_code == 0);
  const json info = json::parse(i.out);
  CHECK(info["voxel_size"] == 0.05);
  CHECK(info["truncation"].get<double>() == Approx(0.15));
  CHECK(info["format_version"] == 1);
  CHECK(info["observed_voxels"] == report["map"]["observed_voxels"]);
  CHECK(info["leaves"] == report["map"]["leaves"]);
  std::vector<std::string> names;
  for (const auto& g : info["grids"]) {
    names.push_back(g["name"]);
    CHECK(g["active_voxels"].get<std::size_t>() >=
          report["map"]["observed_voxels"].get<std::size_t>());
    // The room spans -2..2 m in x and y, 0..2.5 m in z; the band reaches 3 voxels past it.
    for (int a = 0; a < 3; ++a) {
      CHECK(g["bbox_min_m"][a].get<double>() >= (a == 2 ? 0.0 : -2.0) - 0.2);
      CHECK(g["bbox_max_m"][a].get<double>() <= (a == 2 ? 2.5 : 2.0) + 0.2);
    }
  }
  CHECK(names ==
        std::vector<std::string>{"tsdf", "weight", "instance", "instance_weight", "color"});
  CHECK(info["options"]["voxel_size"] == 0.05);

  const fs::path missing = run.out / "no_map.vdb";
  const CommandResult bad = cli("info " + q(missing), run.out / "log_info_bad");
  CHECK(bad.exit_code == 1);
  CHECK_THAT(bad.err, Catch::StartsWith("error: " + missing.string() + ": "));
  const CommandResult bad_mesh =
      cli("mesh " + q(missing) + " " + q(run.out / "x.ply"), run.out / "log_mesh_bad");
  CHECK(bad_mesh.exit_code == 1);
  CHECK_THAT(bad_mesh.err, Catch::StartsWith("error: " + missing.string() + ": "));
  CHECK_FALSE(fs::exists(run.out / "x.ply"));
}

namespace {

// Runs /usr/bin/python3 with pyopenvdb on `script` (argv[1] = map); empty when it can't import.
bool have_pyopenvdb(const fs::path& scratch) {
  return run_command("/usr/bin/python3 -c 'import pyopenvdb'", scratch).exit_code == 0;
}

}  // namespace

TEST_CASE("pyopenvdb reads the float and vector grids and the file metadata of map.vdb") {
  const Run& run = room_run("cli_out_basic");
  REQUIRE(run.result.exit_code == 0);
  if (!have_pyopenvdb(run.out / "log_py")) {
    WARN("skipped: /usr/bin/python3 cannot import pyopenvdb (Debian python3-openvdb)");
    return;
  }
  write_text(run.out / "read_grids.py", R"(import sys, json, pyopenvdb as vdb
path = sys.argv[1]
meta = vdb.readMetadata(path)
print("voxel_size", meta["voxel_size"])
print("truncation", meta["truncation"])
print("format_version", meta["format_version"])
print("instances_json", len(json.loads(meta["instances"])["instances"]))
print("options_voxel_size", json.loads(meta["options"])["voxel_size"])
for name in ["tsdf", "weight", "instance_weight", "color"]:
    g = vdb.read(path, name)
    n = 0
    for item in g.citerOnValues():
        n += item.count
    print(name, type(g).__name__, g.activeVoxelCount(), n, g.transform.voxelSize()[0])
)");
  const CommandResult py =
      run_command("/usr/bin/python3 " + q(run.out / "read_grids.py") + " " + q(run.out / "map.vdb"),
                  run.out / "log_py");
  INFO(py.err);
  REQUIRE(py.exit_code == 0);
  const json report = read_json(run.out / "report.json");
  const CommandResult i = cli("info " + q(run.out / "map.vdb"), run.out / "log_info_py");
  const json info = json::parse(i.out);
  std::istringstream lines(py.out);
  std::map<std::string, std::vector<std::string>> got;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream words(line);
    std::string key, w;
    words >> key;
    while (words >> w) got[key].push_back(w);
  }
  CHECK(std::stod(got["voxel_size"].at(0)) == 0.05);
  CHECK(std::stod(got["truncation"].at(0)) == Approx(0.15));
  CHECK(got["format_version"].at(0) == "1");
  CHECK(got["instances_json"].at(0) == "0");
  CHECK(std::stod(got["options_voxel_size"].at(0)) == 0.05);
  const std::map<std::string, std::string> types{{"tsdf", "FloatGrid"},
                                                 {"weight", "FloatGrid"},
                                                 {"instance_weight", "FloatGrid"},
                                                 {"color", "Vec3SGrid"}};
  for (const auto& [name, type] : types) {
    INFO(name);
    REQUIRE(got[name].size() == 4);
    CHECK(got[name][0] == type);
    std::size_t expected = 0;
    for (const auto& g : info["grids"])
      if (g["name"] == name) expected = g["active_voxels"];
    CHECK(std::stoul(got[name][1]) == expected);
    CHECK(std::stoul(got[name][2]) == expected);  // every active value was read
    CHECK(std::stod(got[name][3]) == Approx(0.05));
  }
}

// Debian's pyopenvdb (OpenVDB 10) wraps only Bool, Float and Vec3S grids, so map.vdb stores the
// instance ids as a float grid of exact integers; Python must read it with the map's topology.
TEST_CASE("pyopenvdb reads the instance grid of map.vdb", "[cli][vdb]") {
  const Run& run = room_run("cli_out_basic");
  REQUIRE(run.result.exit_code == 0);
  if (!have_pyopenvdb(run.out / "log_py_instance")) {
    WARN("skipped: /usr/bin/python3 cannot import pyopenvdb (Debian python3-openvdb)");
    return;
  }
  const CommandResult py = run_command(
      "/usr/bin/python3 -c 'import sys, pyopenvdb as vdb; g = vdb.read(sys.argv[1], \"instance\"); "
      "w = vdb.read(sys.argv[1], \"weight\"); "
      "vals = [v.value for v in g.iterOnValues()]; "
      "assert all(x >= 0 and x == int(x) for x in vals); "
      "print(g.activeVoxelCount(), w.activeVoxelCount())' " +
          q(run.out / "map.vdb"),
      run.out / "log_py_instance");
  INFO(py.err);
  REQUIRE(py.exit_code == 0);
  const json report = read_json(run.out / "report.json");
  const std::string observed = std::to_string(report["map"]["observed_voxels"].get<long long>());
  CHECK(py.out == observed + " " + observed + "\n");
}

TEST_CASE("reconstruct: a -inf pose frame is skipped with a warning and counted") {
  const fs::path seq = room_copy("cli_seq_inf_pose", 4);
  const fs::path pose = pose_file(seq, Layout::kScanNet, 2);
  write_text(
      pose, "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n");
  const fs::path out = fresh_dir("cli_out_inf_pose");
  const CommandResult r = cli("reconstruct --sequence " + q(seq) + " --out " + q(out), out / "log");
  INFO(r.err);
  CHECK(r.exit_code == 0);
  CHECK(r.err == "warning: " + pose.string() + ": non-finite pose, frame skipped\n");
  const json report = read_json(out / "report.json");
  CHECK(report["frames"]["integrated"] == 3);
  CHECK(report["frames"]["skipped_pose"] == 1);
  CHECK_THAT(r.out, Catch::StartsWith("3 frames integrated (1 skipped)"));
}

TEST_CASE("reconstruct: bad input through the command line") {
  const fs::path scratch = fresh_dir("cli_bad");
  auto reconstruct = [&](const fs::path& seq, const fs::path& out, const std::string& extra = "") {
    return cli("reconstruct --sequence " + q(seq) + " --out " + q(out) + " " + extra,
               scratch / "log");
  };
  const fs::path out = scratch / "out";

  SECTION("missing sequence directory") {
    const fs::path seq = scratch / "nowhere";
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + seq.string() + ": sequence directory does not exist\n");
    CHECK_FALSE(fs::exists(out));
  }
  SECTION("missing intrinsics") {
    const fs::path seq = room_copy("cli_seq_no_k");
    fs::remove_all(seq / "intrinsic");
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + (seq / "intrinsic" / "intrinsic_depth.txt").string() +
                       ": depth intrinsics are missing\n");
  }
  SECTION("corrupt depth PNG: an error, or with --skip-bad-frames a warning") {
    const fs::path seq = room_copy("cli_seq_bad_png");
    const fs::path depth = depth_file(seq, Layout::kScanNet, 1);
    truncate_file(depth, fs::file_size(depth) / 3);
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    // One line, ours: the decoder prints nothing of its own (libpng's "libpng error: ...").
    CHECK(r.err == "error: " + depth.string() + ": cannot decode image (PNG: end of stream)\n");
    CHECK_FALSE(fs::exists(out / "map.vdb"));
    CHECK_FALSE(fs::exists(out / "report.json"));

    const CommandResult s = reconstruct(seq, out, "--skip-bad-frames");
    INFO(s.err);
    CHECK(s.exit_code == 0);
    CHECK(s.err == "warning: " + depth.string() +
                       ": cannot decode image (PNG: end of stream), frame skipped\n");
    const json report = read_json(out / "report.json");
    CHECK(report["frames"]["integrated"] == 2);
    CHECK(report["frames"]["skipped_bad_input"] == 1);
    CHECK(fs::exists(out / "map.vdb"));
  }
  SECTION("truncated colour JPEG and panoptic PNG: one line each, ours") {
    const fs::path seq = fresh_dir("cli_seq_bad_jpeg");
    write_room_sequence(seq, 3, 160, 120, true);
    const fs::path color = color_file(seq, Layout::kScanNet, 1);
    truncate_file(color, fs::file_size(color) / 2);
    CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + color.string() +
                       ": cannot decode image (JPEG: Premature end of JPEG file)\n");
    const CommandResult s = reconstruct(seq, out, "--no-color --segmentation panoptic");
    CHECK(s.exit_code == 0);
    CHECK(s.err.empty());
    const fs::path panoptic = seq / "panoptic" / "2.png";
    REQUIRE(fs::exists(panoptic));
    truncate_file(panoptic, fs::file_size(panoptic) / 2);
    r = reconstruct(seq, out, "--no-color --segmentation panoptic");
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + panoptic.string() + ": cannot decode image (PNG: end of stream)\n");
  }
  SECTION("depth-only sequence: one warning, integrated without colour") {
    const fs::path seq = room_copy("cli_seq_depth_only");
    fs::remove_all(seq / "color");
    const CommandResult r = reconstruct(seq, out);
    INFO(r.err);
    CHECK(r.exit_code == 0);
    CHECK(r.err == "warning: " + seq.string() +
                       ": no colour images (no color/ folder), integrating depth only\n");
    const json report = read_json(out / "report.json");
    CHECK(report["frames"]["integrated"] == 3);
    CHECK(report["options"]["color"] == false);
  }
  SECTION("one colour file missing: an error naming it, or a skipped frame") {
    const fs::path seq = room_copy("cli_seq_color_missing");
    const fs::path color = color_file(seq, Layout::kScanNet, 2);
    fs::remove(color);
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + color.string() + ": file is missing\n");
    const CommandResult s = reconstruct(seq, out, "--skip-bad-frames");
    CHECK(s.exit_code == 0);
    CHECK(s.err == "warning: " + color.string() + ": file is missing, frame skipped\n");
    CHECK(read_json(out / "report.json")["frames"]["skipped_bad_input"] == 1);
  }
  SECTION("output directory that cannot be created") {
    write_text(scratch / "a_file", "x");
    const fs::path bad_out = scratch / "a_file" / "out";
    const CommandResult r = reconstruct(room(), bad_out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + bad_out.string() + ": cannot create output directory\n");
  }
  SECTION("unknown --segmentation value") {
    const CommandResult r = reconstruct(room(), out, "--segmentation coco");
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: --segmentation: must be none, panoptic or scannet-gt, not 'coco'\n");
  }
  SECTION("--scale 0") {
    const CommandResult r = reconstruct(room(), out, "--scale 0");
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: --scale must be in (0, 1]\n");
  }
  SECTION("scannet-gt without --label-map") {
    const CommandResult r = reconstruct(room(), out, "--segmentation scannet-gt");
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: --label-map: required with --segmentation scannet-gt\n");
  }
  SECTION("empty sequence") {
    const fs::path seq = scratch / "empty";
    fs::create_directories(seq / "depth");
    fs::create_directories(seq / "pose");
    write_intrinsics(seq, Layout::kScanNet, test_camera());
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK(r.err == "error: " + seq.string() + ": sequence holds no depth frames\n");
  }
  SECTION("every pose invalid") {
    const fs::path seq = room_copy("cli_seq_all_bad_poses");
    for (int n = 0; n < 3; ++n)
      write_text(pose_file(seq, Layout::kScanNet, n),
                 n == 1 ? "2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n"
                        : "nan nan nan nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
    const CommandResult r = reconstruct(seq, out);
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.err, Catch::Contains("warning: " + pose_file(seq, Layout::kScanNet, 1).string() +
                                      ": non-rigid pose, frame skipped\n"));
    CHECK_THAT(r.err,
               Catch::EndsWith("error: " + seq.string() + ": no frame could be integrated\n"));
    CHECK_FALSE(fs::exists(out / "map.vdb"));
  }
}

TEST_CASE("reconstruct --segmentation panoptic: instances.json and per-frame association stats") {
  const Run& run = room_run("cli_out_panoptic", "--segmentation panoptic");
  INFO(run.result.err);
  REQUIRE(run.result.exit_code == 0);
  CHECK(run.result.err.empty());  // every segment id is known
  REQUIRE(fs::exists(run.out / "instances.json"));
  const json report = read_json(run.out / "report.json");
  CHECK(report["segmentation"] == "panoptic");
  CHECK(report["segmentation_warnings"] == 0);
  const json& per_frame = report["per_frame"];
  REQUIRE(per_frame.size() == 10);
  for (std::size_t i = 0; i < per_frame.size(); ++i) {
    INFO("frame " << i);
    const json& f = per_frame[i];
    CHECK(f["frame"] == static_cast<int>(i));
    CHECK(f["detections"] == 2);  // the two spheres; the room is stuff
    CHECK(f["stuff_segments"] == 1);
    CHECK(f["new_ids"] == (i == 0 ? 2 : 0));
    CHECK(f["matches"] == (i == 0 ? 0 : 2));
    CHECK(f["targets"] == (i == 0 ? 0 : 2));
  }
  // One wall instance (stuff) and one instance per sphere, with the right classes.
  const json table = read_json(run.out / "instances.json");
  REQUIRE(table["instances"].size() == 3);
  std::map<int, int> things_by_class;
  int walls = 0;
  for (const auto& inst : table["instances"]) {
    if (!inst["thing"].get<bool>()) {
      ++walls;
      CHECK(inst["class"] == 1);
    } else {
      ++things_by_class[inst["class"].get<int>()];
    }
    CHECK(inst["first_frame"] == 0);
    CHECK(inst["last_frame"] == 9);
  }
  CHECK(walls == 1);
  CHECK(things_by_class == std::map<int, int>{{5, 1}, {7, 1}});
  CHECK(report["map"]["instances"] == 3);

  // Mesh labels follow the surfaces: sphere 2 chair (5), sphere 3 table (7), the room wall (1).
  const Mesh mesh = read_ply(run.out / "mesh.ply");
  REQUIRE(mesh.labels.size() == mesh.vertices.size());
  std::map<int, int> right, total;
  const std::map<int, int> label_of{{1, 1}, {2, 5}, {3, 7}};
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const int id = nearest_primitive(mesh.vertices[i].cast<double>());
    ++total[id];
    right[id] += mesh.labels[i] == label_of.at(id);
  }
  for (int id : {1, 2, 3}) {
    INFO("primitive " << id);
    REQUIRE(total[id] > 50);
    CHECK(right[id] > 0.9 * total[id]);
  }
}

TEST_CASE("reconstruct --preset released: the released code's settings, explicit flags win") {
  const Run& run =
      room_run("cli_out_preset", "--segmentation panoptic --preset released --depth-max 6");
  INFO(run.result.err);
  REQUIRE(run.result.exit_code == 0);
  const json report = read_json(run.out / "report.json");
  const json& o = report["options"];
  CHECK(o["association"] == "hungarian");
  CHECK(o["threshold_rule"] == "released");
  CHECK(o["vote_rule"] == "released");
  CHECK(o["carve"] == true);
  CHECK(o["truncation"] == 0.15);
  CHECK(o["scale"] == 0.5);
  CHECK(o["outliers"] == "gaussian");
  CHECK(o["min_segment_pixels"] == 0);
  CHECK(o["merge_instances"] == false);
  CHECK(o["depth_max"] == 6.0);                // given: kept
  CHECK(report["frames"]["integrated"] == 1);  // every 10th of 10 frames
  const json defaults = read_json(room_run("cli_out_panoptic", "--segmentation panoptic").out /
                                  "report.json")["options"];
  CHECK(defaults["association"] == "lap");
  CHECK(defaults["merge_instances"] == true);
  CHECK(defaults["lap_union"] == "weighted");
  CHECK(defaults["lap_established_votes"] == 4.0);
  CHECK(defaults["merge_apart_ratio"] == 1.5);
  CHECK(defaults["merge_min_together"] == 3);
  CHECK(defaults["merge_min_age"] == 30);
  CHECK(defaults["merge_deficit"] == 0.3);
  const json merging =
      read_json(room_run("cli_out_merging",
                         "--segmentation panoptic --merge-apart-ratio 4.5 --merge-min-together 5 "
                         "--merge-deficit 0")
                    .out /
                "report.json")["options"];
  CHECK(merging["merge_apart_ratio"] == 4.5);
  CHECK(merging["merge_min_together"] == 5);
  CHECK(merging["merge_deficit"] == 0.0);
}

TEST_CASE("reconstruct: the gated LAP's options are checked") {
  for (const std::string bad : {"--class-weight 1.5",
                                "--birth-iou -0.1",
                                "--birth-iou 1",
                                "--containment -1",
                                "--merge sometimes",
                                "--vote-weight two",
                                "--lap-union some",
                                "--association Lap",
                                "--preset paper",
                                "--merge-apart-ratio -1",
                                "--merge-min-together 0",
                                "--merge-min-age -1",
                                "--merge-deficit 1",
                                "--merge-deficit -0.5",
                                "--split-share 1.5",
                                "--split-share -0.1",
                                "--split-min-apart -1",
                                "--fragment-inside 1.5",
                                "--fragment-inside -0.5",
                                "--merge-count-touching maybe",
                                "--split-min-apart-share 2"}) {
    INFO(bad);
    const fs::path out = fresh_dir("cli_bad_lap");
    const CommandResult r = cli("reconstruct --sequence " + q(room()) + " --out " + q(out) +
                                    " --segmentation panoptic " + bad,
                                out / "log");
    CHECK(r.exit_code != 0);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') <= 2);
    CHECK_FALSE(fs::exists(out / "map.vdb"));
  }
}

TEST_CASE("number options out of range name the option in one short line") {
  // CLI11's NonNegativeNumber / PositiveNumber would print DBL_MAX in 309 digits.
  const fs::path d = fresh_dir("cli_bad_numbers");
  const std::string help = "Run with --help for more information.\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"reconstruct --sequence s --out o --part-min-whole -1",
       "--part-min-whole: must be a non-negative number, not -1\n"},
      {"reconstruct --sequence s --out o --fragment-frames x",
       "--fragment-frames: must be a non-negative number, not x\n"},
      {"reconstruct --sequence s --out o --merge-min-together 0",
       "--merge-min-together: must be a positive number, not 0\n"},
      {"evaluate --gt g --label-map l --scene s --prediction p --max-distance -0.1",
       "--max-distance: must be a non-negative number, not -0.1\n"},
      {"simulate --out o --seg-error-episodes -2",
       "--seg-error-episodes: must be a non-negative number, not -2\n"},
      {"reconstruct --sequence s --out o --split-min-apart -1",
       "--split-min-apart: must be a non-negative number, not -1\n"},
      {"simulate --out o --seg-missed-stuff 1.5",
       "--seg-missed-stuff: Value 1.5 not in range 0.000000 to 1.000000\n"}};
  int n = 0;
  for (const auto& [args, message] : cases) {
    INFO(args);
    const CommandResult r = cli(args, d / std::to_string(n++));
    CHECK(r.exit_code != 0);
    CHECK(r.err == message + help);
  }
}

TEST_CASE(
    "reconstruct runs on glibc's huge-page malloc unless told not to, with the same outputs") {
  // Each run starts from a known GLIBC_TUNABLES, whatever the environment of the test.
  auto run = [](const std::string& name, const std::string& env) {
    const fs::path out = fresh_dir(name);
    Run r{out,
          run_command("env -u GLIBC_TUNABLES -u PANOPTICVDB_HUGE_PAGES " + env + " '" + PVDB_CLI +
                          "' reconstruct --sequence " + q(room()) + " --out " + q(out),
                      out / "log")};
    REQUIRE(r.result.exit_code == 0);
    return std::make_pair(r, read_json(out / "report.json")["allocator"]);
  };
  const auto [on, on_report] = run("cli_out_huge", "");
  CHECK(on_report["huge_pages"] == true);
  CHECK(on_report["glibc_tunables"] == "glibc.malloc.hugetlb=1");
  const auto [off, off_report] = run("cli_out_huge_off", "PANOPTICVDB_HUGE_PAGES=0");
  CHECK(off_report["huge_pages"] == false);
  CHECK(off_report["glibc_tunables"] == "");
  check_same_outputs(on, off);
  // The user's own tunables are kept, and their choice of this one wins.
  const auto [kept, kept_report] =
      run("cli_out_huge_kept", "GLIBC_TUNABLES=glibc.malloc.tcache_count=0");
  CHECK(kept_report["huge_pages"] == true);
  CHECK(kept_report["glibc_tunables"] == "glibc.malloc.tcache_count=0:glibc.malloc.hugetlb=1");
  const auto [chosen, chosen_report] =
      run("cli_out_huge_user", "GLIBC_TUNABLES=glibc.malloc.hugetlb=0");
  CHECK(chosen_report["huge_pages"] == false);
  CHECK(chosen_report["glibc_tunables"] == "glibc.malloc.hugetlb=0");
  check_same_outputs(on, chosen);
}
