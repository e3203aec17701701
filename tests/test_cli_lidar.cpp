// `panopticvdb simulate --sensor lidar` end to end: a simulated street drive reconstructed from
// its exact per-point labels scores PQ >= 80 on its own GT points (measured 87.3), the
// predicted-style labels reconstruct too, and LiDAR-only / RGB-D-only options are one-line errors.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "fixtures.h"

namespace fs = std::filesystem;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

// 40 scans (40 m of the street) at 1000 azimuth steps; GT within 30 m of the sensor, where
// the scans sample even 4 cm thin signs and fences densely enough to mesh at 10 cm voxels.
const fs::path& street() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("cli_lidar_street");
    const CommandResult r =
        cli("simulate --sensor lidar --size street --scans 40 "
            "--azimuth-steps 1000 --gt-max-range 30 --seg-errors 0.5 "
            "--out " +
                q(d / "seq"),
            d / "log");
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    return d / "seq";
  }();
  return dir;
}

json reconstruct_and_evaluate(const fs::path& seq, const fs::path& out, const std::string& extra) {
  const CommandResult r = cli("reconstruct --sequence " + q(seq) + " --out " + q(out) +
                                  " --voxel-size 0.1 --truncation 0.3 --segmentation points "
                                  "--threads 2 " +
                                  extra,
                              out / "log");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const CommandResult e =
      cli("evaluate --gt-points " + q(street() / "gt_points.ply") + " --prediction " +
              q(out / "mesh.ply") + " --json " + q(out / "evaluation.json"),
          out / "log_eval");
  INFO(e.err);
  REQUIRE(e.exit_code == 0);
  return read_json(out / "evaluation.json");
}

}  // namespace

TEST_CASE("simulate lidar: the street reconstructed from exact labels scores PQ >= 80") {
  const fs::path out = fresh_dir("cli_lidar_exact");
  const json report = reconstruct_and_evaluate(street(), out, "");
  const json frames = read_json(out / "report.json")["frames"];
  CHECK(frames["integrated"] == 40);
  INFO(report.dump(1));
  CHECK(report["all"]["PQ"].get<double>() >= 80.0);
  CHECK(report["things"]["PQ"].get<double>() >= 80.0);
  CHECK(report["stuff"]["PQ"].get<double>() >= 80.0);
  // Cars, people, road, sidewalk, buildings, ...: 13 of the 19 classes are present.
  CHECK(report["all"]["classes"] == 13);
}

TEST_CASE("simulate lidar: the predicted-style labels are a sequence reconstruct reads") {
  const fs::path out = fresh_dir("cli_lidar_predicted");
  const json report = reconstruct_and_evaluate(street() / "predicted", out, "--association lap");
  INFO(report.dump(1));
  CHECK(report["all"]["PQ"].get<double>() >= 70.0);
  CHECK(report["all"]["PQ"].get<double>() <= 95.0);
}

TEST_CASE("simulate: options of the other sensor are one-line errors") {
  const fs::path d = fresh_dir("cli_lidar_errors");
  CommandResult r = cli("simulate --sensor lidar --frames 5 --out " + q(d / "a"), d / "1");
  CHECK(r.exit_code != 0);
  CHECK(r.err == "error: --frames: applies to --sensor rgbd only\n");
  r = cli("simulate --sensor lidar --seg-detector-errors --out " + q(d / "e"), d / "5");
  CHECK(r.exit_code != 0);
  CHECK(r.err == "error: --seg-detector-errors: applies to --sensor rgbd only\n");
  r = cli("simulate --sensor lidar --size room --out " + q(d / "b"), d / "2");
  CHECK(r.err == "error: --size: unknown LiDAR scene size 'room' (expected street or town)\n");
  r = cli("simulate --scans 3 --out " + q(d / "c"), d / "3");
  CHECK(r.err == "error: --scans: applies to --sensor lidar only\n");
  r = cli("simulate --sensor lidar --scans 300 --out " + q(d / "d"), d / "4");
  CHECK(r.err ==
        "error: --scans: 300 scans need 299.0 m of route; the route is 190.0 m long (at most 191 "
        "scans)\n");
  CHECK(!fs::exists(d / "d"));
  r = cli("simulate --sensor lidar --blocks 4 --out " + q(d / "e"), d / "5");
  CHECK(r.err == "error: --blocks: applies to --size town only\n");
  r = cli("simulate --sensor lidar --size town --blocks 0 --out " + q(d / "f"), d / "6");
  CHECK(r.err == "error: --blocks: must be within 1..20\n");
  r = cli("simulate --blocks 4 --out " + q(d / "g"), d / "7");
  CHECK(r.err == "error: --blocks: applies to --sensor lidar only\n");
  r = cli("simulate --sensor lidar --size town --blocks 1 --scans 300 --out " + q(d / "h"),
          d / "8");
  CHECK(r.err ==
        "error: --scans: 300 scans need 299.0 m of route; the route is 263.1 m long (at most 264 "
        "scans)\n");
  for (const char* dir : {"e", "f", "g", "h"}) CHECK(!fs::exists(d / dir));
  r = cli("simulate --second-sensor 1,0,0,0,0,0 --out " + q(d / "i"), d / "9");
  CHECK(r.err == "error: --second-sensor: applies to --sensor lidar only\n");
  r = cli("simulate --sensor lidar --second-sensor 1,0,0 --out " + q(d / "j"), d / "10");
  CHECK(r.exit_code != 0);
  CHECK(r.err.find("--second-sensor") != std::string::npos);
}

TEST_CASE("simulate lidar: a two-sensor rig reconstructs into one map that sees more") {
  // The second sensor rolled 90 degrees, 0.3 m above the first, sweeps vertical planes (as
  // KITTI-360's push-broom SICK): it sees the facades, tree crowns and signs above the first
  // sensor's highest beam (+2 degrees), which the GT of both sensors' hits holds.
  const fs::path d = fresh_dir("cli_lidar_rig");
  const fs::path seq = d / "seq";
  CommandResult r =
      cli("simulate --sensor lidar --size street --scans 20 --azimuth-steps 1000 "
          "--gt-max-range 30 --second-sensor 0,0,0.3,90,0,0 --out " +
              q(seq),
          d / "log");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const std::string mapping = " --voxel-size 0.1 --truncation 0.3 --segmentation points ";
  auto run = [&](const std::string& name, const std::string& extra) {
    const fs::path out = d / name;
    const CommandResult rec =
        cli("reconstruct --sequence " + q(seq) + " --out " + q(out) + mapping + extra, out / "log");
    INFO(rec.err);
    REQUIRE(rec.exit_code == 0);
    const CommandResult e =
        cli("evaluate --gt-points " + q(seq / "gt_points.ply") + " --prediction " +
                q(out / "mesh.ply") + " --json " + q(out / "evaluation.json"),
            out / "log_eval");
    INFO(e.err);
    REQUIRE(e.exit_code == 0);
    return std::make_pair(read_json(out / "report.json"), read_json(out / "evaluation.json"));
  };
  const auto [single_report, single] = run("single", "");
  const auto [rig_report, rig] = run("rig", "--rig-sensor " + q(seq / "sensor1") + " --threads 2");
  CHECK(single_report["frames"]["integrated"] == 20);
  CHECK(rig_report["frames"]["integrated"] == 40);
  CHECK(rig_report["rig_sensors"].size() == 1);
  // Against the GT of both sensors' hits the rig's map scores far higher (measured 90.5 against
  // 71.0: vegetation 94.7 against 0, one crown-less segment under half the GT's).
  INFO(single.dump(1) << rig.dump(1));
  CHECK(rig["all"]["PQ"].get<double>() > single["all"]["PQ"].get<double>() + 10);
  CHECK(rig["all"]["PQ"].get<double>() >= 85.0);
  // The same map for one thread; --frame-step 2 takes every 2nd scan of each sensor.
  const auto [one_thread_report, one_thread] =
      run("rig_1", "--rig-sensor " + q(seq / "sensor1") + " --threads 1");
  CHECK(read_text(d / "rig_1" / "map.vdb") == read_text(d / "rig" / "map.vdb"));
  CHECK(read_text(d / "rig_1" / "mesh.ply") == read_text(d / "rig" / "mesh.ply"));
  const auto [stepped_report, stepped] =
      run("rig_step", "--rig-sensor " + q(seq / "sensor1") + " --frame-step 2");
  CHECK(stepped_report["frames"]["selected"] == 20);
  // A rig run that fails on sensor 1's scan 5 (position 11) resumes from its checkpoint at 8 to
  // the same map; a resume with another rig is refused.
  const fs::path bin = seq / "sensor1" / "velodyne" / "000005.bin", kept = d / "kept.bin";
  fs::copy_file(bin, kept);
  fs::resize_file(bin, 17);
  const std::string rig_options = "--rig-sensor " + q(seq / "sensor1") + mapping;
  r = cli("reconstruct --sequence " + q(seq) + " --out " + q(d / "resumed") + " " + rig_options +
              " --checkpoint-every 4",
          d / "log_broken");
  CHECK(r.err == "error: " + bin.string() +
                     ": size of 17 bytes is not a multiple of 16 (float32 x y z reflectance per "
                     "point)\n");
  CHECK(read_json(d / "resumed" / "checkpoint" / "checkpoint.json")["next_position"] == 8);
  fs::remove(bin);
  fs::copy_file(kept, bin);
  r = cli("reconstruct --sequence " + q(seq) + " --out " + q(d / "resumed") + mapping + "--resume",
          d / "log_other_rig");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find("options differ from the interrupted run's: --rig-sensor") != std::string::npos);
  r = cli("reconstruct --sequence " + q(seq) + " --out " + q(d / "resumed") + " " + rig_options +
              " --resume",
          d / "log_resumed");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(read_json(d / "resumed" / "report.json")["resumed_at_position"] == 8);
  CHECK(read_text(d / "resumed" / "mesh.ply") == read_text(d / "rig" / "mesh.ply"));
  CHECK(read_text(d / "resumed" / "instances.json") == read_text(d / "rig" / "instances.json"));
  // --rig-sensor merges range sensors only.
  r = cli("reconstruct --sequence " + q(seq) + " --rig-sensor " + q(d) + " --out " + q(d / "bad"),
          d / "log_bad");
  CHECK(r.err == "error: " + d.string() +
                     ": not a point-cloud layout (KITTI velodyne/ or points/ + pose/): a rig's "
                     "sensors are range sensors\n");
}
