// End-to-end runs of `panopticvdb reconstruct` on the shared real data (../shared/data): a
// 7-Scenes clip at 5 cm (full and half resolution) and ScanNet-sim frames with ScanNet 2D ground
// truth. Each test skips with a warning when the data is absent.
#include <catch2/catch.hpp>
#include <map>
#include <nlohmann/json.hpp>

#include "fixtures.h"
#include "io/ply.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

const fs::path kData = PVDB_SHARED_DATA;

bool have(const fs::path& path) {
  if (fs::exists(path)) return true;
  WARN("skipped: " << path.string() << " is absent (shared data not available)");
  return false;
}

CommandResult reconstruct(const fs::path& sequence, const fs::path& out, const std::string& extra) {
  return run_command(std::string("'") + PVDB_CLI + "' reconstruct --sequence " + q(sequence) +
                         " --out " + q(out) + " " + extra,
                     out / "log");
}

}  // namespace

TEST_CASE("7-Scenes: the first 30 frames at 5 cm, full and half resolution") {
  const fs::path seq = kData / "7scenes-1000";
  if (!have(seq)) return;
  json reports[2];
  const char* const scales[2] = {"1", "0.5"};
  for (int s = 0; s < 2; ++s) {
    const fs::path out = fresh_dir(std::string("shared_7scenes_") + scales[s]);
    const CommandResult r = reconstruct(
        seq, out, std::string("--max-frames 30 --voxel-size 0.05 --scale ") + scales[s]);
    INFO("scale " << scales[s] << ": " << r.err);
    REQUIRE(r.exit_code == 0);
    const json report = read_json(out / "report.json");
    CHECK(report["layout"] == "7scenes");
    CHECK(report["frames"]["integrated"] == 30);
    CHECK(report["frames"]["skipped_pose"] == 0);
    // A Kinect at 0.5-3 m sees a few m^2 of a desk scene in one second of motion; at 5 cm the
    // +-15 cm band holds about 2400 voxels per m^2 of surface.
    const std::size_t observed = report["map"]["observed_voxels"];
    CHECK(observed > 5000);
    CHECK(observed < 60000);
    const Mesh mesh = read_ply(out / "mesh.ply");
    CHECK(mesh.vertices.size() > 1000);
    CHECK(mesh.faces.size() > 1000);
    CHECK(mesh.vertices.size() == report["mesh"]["vertices"].get<std::size_t>());
    reports[s] = report;
  }
  // Half resolution loses detail, not surface: the same voxels to within 10 %.
  const double full = reports[0]["map"]["observed_voxels"],
               half = reports[1]["map"]["observed_voxels"];
  CHECK(half == Approx(full).epsilon(0.1));
}

TEST_CASE("ScanNet-sim: 20 frames with ScanNet 2D ground truth, persistent stuff ids") {
  const fs::path seq = kData / "scannet-sim-scene0000_00";
  const fs::path table = kData / "scannet-scene0000_00-gt" / "scannet-labels.v1.combined.tsv";
  if (!have(seq) || !have(table)) return;
  const fs::path out = fresh_dir("shared_scannet_sim");
  const CommandResult r =
      reconstruct(seq, out, "--max-frames 20 --segmentation scannet-gt --label-map " + q(table));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const json report = read_json(out / "report.json");
  CHECK(report["layout"] == "scannet");
  CHECK(report["frames"]["integrated"] == 20);
  REQUIRE(report["per_frame"].size() == 20);
  std::size_t new_things = 0;
  for (const auto& f : report["per_frame"]) {
    CHECK(f["stuff_segments"].get<int>() >= 1);
    CHECK(f["matches"].get<int>() <= f["detections"].get<int>());
    new_things += f["new_ids"].get<std::size_t>();
  }

  const json table_json = read_json(out / "instances.json");
  std::map<int, int> stuff_per_class;
  std::size_t things = 0;
  for (const auto& inst : table_json["instances"]) {
    if (inst["thing"].get<bool>()) {
      ++things;
      continue;
    }
    const int cls = inst["class"];
    ++stuff_per_class[cls];
    CHECK((cls == 1 || cls == 2));  // ScanNet-20 stuff: wall, floor
    // The one id of a stuff class lives from the first frame that shows it to the last.
    CHECK(inst["last_frame"].get<int>() - inst["first_frame"].get<int>() >= 10);
  }
  CHECK(things == new_things);           // every thing id was announced by some frame's new_ids
  CHECK(things >= 5);                    // chairs, tables, a bed, ... of scene0000_00
  CHECK(stuff_per_class.count(1) == 1);  // both are in view from the first frames
  CHECK(stuff_per_class.count(2) == 1);
  for (const auto& [cls, n] : stuff_per_class) {
    INFO("stuff class " << cls);
    CHECK(n == 1);
  }
  CHECK(report["map"]["instances"] == things + stuff_per_class.size());
}
