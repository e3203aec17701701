// TUM RGB-D, Replica (NICE-SLAM) and Redwood / Open3D sequences: the generated room written in
// each layout reads back as the same frames (depth in metres, colour, poses) as its ScanNet
// original, and reconstructs to the same map; association by timestamps, intrinsics sources
// and the layouts' one-line errors.
#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "fixtures.h"
#include "input_error.h"
#include "io/sequence.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;
using nlohmann::json;

namespace {

constexpr int kFrames = 6, kWidth = 160, kHeight = 120;

const fs::path& scannet_room() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("layouts_scannet");
    write_room_sequence(d, kFrames, kWidth, kHeight, false);
    return d;
  }();
  return dir;
}

std::string numbers_text(const Eigen::Matrix4d& m, bool one_line) {
  std::string text;
  char buf[40];
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof buf, "%.17g", m(r, c));
      text += buf;
      text += c < 3 ? " " : "";
    }
    text += one_line ? (r < 3 ? " " : "\n") : "\n";
  }
  return text;
}

// The room's depth in another unit: mm * units_per_metre / 1000, rounded.
void write_scaled_depth(const fs::path& from, const fs::path& to, double units_per_metre) {
  const cv::Mat mm = cv::imread(from.string(), cv::IMREAD_UNCHANGED);
  cv::Mat out(mm.rows, mm.cols, CV_16U);
  for (int v = 0; v < mm.rows; ++v)
    for (int u = 0; u < mm.cols; ++u)
      out.at<std::uint16_t>(v, u) = static_cast<std::uint16_t>(
          std::lround(mm.at<std::uint16_t>(v, u) * units_per_metre / 1000.0));
  write_image(to, out, false);
}

Eigen::Matrix4d room_pose_read(int i) {
  return read_pose(pose_file(scannet_room(), Layout::kScanNet, i).string()).camera_to_world;
}

// TUM: depth at t_i = 10 + i/30 s, colour 5 ms later, ground truth at 100 Hz around them; frame
// 3's colour is 25 ms late (beyond 0.02 s) and is left out unless allowed.
fs::path tum_room() {
  const fs::path d = fresh_dir("layouts_tum");
  const Intrinsics k = test_camera(kWidth, kHeight);
  write_text(d / "camera.txt", std::to_string(k.fx) + " 0 " + std::to_string(k.cx) + "\n0 " +
                                   std::to_string(k.fy) + " " + std::to_string(k.cy) + "\n0 0 1\n");
  std::string depth = "# depth maps\n# file: 'room'\n# timestamp filename\n", rgb = depth, gt;
  gt = "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n";
  char line[256];
  for (int i = 0; i < kFrames; ++i) {
    const double t = 10 + i / 30.0, tc = t + (i == 3 ? 0.025 : 0.005);
    char depth_name[64], rgb_name[64];
    std::snprintf(depth_name, sizeof depth_name, "depth/%.6f.png", t);
    std::snprintf(rgb_name, sizeof rgb_name, "rgb/%.6f.jpg", tc);
    depth += std::string(line, std::snprintf(line, sizeof line, "%.6f ", t)) + depth_name + "\n";
    rgb += std::string(line, std::snprintf(line, sizeof line, "%.6f ", tc)) + rgb_name + "\n";
    write_scaled_depth(depth_file(scannet_room(), Layout::kScanNet, i), d / depth_name, 5000);
    fs::create_directories(d / "rgb");
    fs::copy_file(color_file(scannet_room(), Layout::kScanNet, i), d / rgb_name);
    const Eigen::Matrix4d m = room_pose_read(i);
    const Eigen::Quaterniond q(Eigen::Matrix3d(m.topLeftCorner<3, 3>()));
    for (double dt : {-0.004, 0.0, 0.006}) {  // the nearest is the frame's own pose
      const Eigen::Vector3d p = m.topRightCorner<3, 1>() + Eigen::Vector3d(dt, 0, 0);
      std::snprintf(line, sizeof line, "%.6f %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", t + dt,
                    p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w());
      gt += line;
    }
  }
  write_text(d / "depth.txt", depth);
  write_text(d / "rgb.txt", rgb);
  write_text(d / "groundtruth.txt", gt);
  return d;
}

fs::path replica_room() {
  const fs::path d = fresh_dir("layouts_replica");
  const Intrinsics k = test_camera(kWidth, kHeight);
  json params = {{"camera",
                  {{"w", kWidth},
                   {"h", kHeight},
                   {"fx", k.fx},
                   {"fy", k.fy},
                   {"cx", k.cx},
                   {"cy", k.cy},
                   {"scale", 6553.5}}}};
  write_text(d / "cam_params.json", params.dump());
  std::string traj;
  for (int i = 0; i < kFrames; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "depth%06d.png", i);
    write_scaled_depth(depth_file(scannet_room(), Layout::kScanNet, i), d / "results" / name,
                       6553.5);
    std::snprintf(name, sizeof name, "frame%06d.jpg", i);
    fs::copy_file(color_file(scannet_room(), Layout::kScanNet, i), d / "results" / name);
    traj += numbers_text(room_pose_read(i), true);
  }
  write_text(d / "traj.txt", traj);
  return d;
}

fs::path redwood_room() {
  const fs::path d = fresh_dir("layouts_redwood");
  const Intrinsics k = test_camera(kWidth, kHeight);
  json intrinsic = {{"width", kWidth},
                    {"height", kHeight},
                    {"intrinsic_matrix", {k.fx, 0, 0, 0, k.fy, 0, k.cx, k.cy, 1}}};
  write_text(d / "camera_intrinsic.json", intrinsic.dump());
  std::string log;
  for (int i = 0; i < kFrames; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "%06d", i);
    fs::create_directories(d / "depth");
    fs::create_directories(d / "color");
    fs::copy_file(depth_file(scannet_room(), Layout::kScanNet, i),
                  d / "depth" / (std::string(name) + ".png"));
    fs::copy_file(color_file(scannet_room(), Layout::kScanNet, i),
                  d / "color" / (std::string(name) + ".jpg"));
    log += std::to_string(i) + " " + std::to_string(i) + " " + std::to_string(i + 1) + "\n" +
           numbers_text(room_pose_read(i), false);
  }
  write_text(d / "trajectory.log", log);
  return d;
}

// Frame i of `seq` against frame i of the ScanNet original.
void require_same_frames(const Sequence& seq, double depth_tolerance, double pose_tolerance) {
  const Sequence ref = Sequence::open(scannet_room());
  REQUIRE(seq.size() == ref.size());
  CHECK(seq.depth_intrinsics().fx == Approx(ref.depth_intrinsics().fx));
  CHECK(seq.depth_intrinsics().cy == Approx(ref.depth_intrinsics().cy));
  CHECK(seq.depth_intrinsics().width == kWidth);
  for (std::size_t i = 0; i < seq.size(); ++i) {
    const FrameData a = seq.load(i, true), b = ref.load(i, true);
    REQUIRE(a.pose.status == PoseStatus::kValid);
    CHECK((a.pose.camera_to_world - b.pose.camera_to_world).cwiseAbs().maxCoeff() <=
          pose_tolerance);
    CHECK(cv::norm(a.depth, b.depth, cv::NORM_INF) <= depth_tolerance);
    CHECK(cv::norm(a.color, b.color, cv::NORM_INF) == 0);
  }
}

CommandResult reconstruct(const fs::path& seq, const std::string& name,
                          const std::string& extra = "") {
  const fs::path out = fresh_dir(name);
  return cli(
      "reconstruct --sequence " + q(seq) + " --out " + q(out) + " --voxel-size 0.05 " + extra,
      out / "log");
}

std::size_t observed_voxels(const std::string& name) {
  return read_json(scratch_root() / name / "report.json")["map"]["observed_voxels"];
}

}  // namespace

TEST_CASE(
    "TUM RGB-D: timestamps associated within --max-time-diff, quaternion poses, depth / 5000") {
  const fs::path tum = tum_room();
  SequenceOptions options;
  options.tum_camera = (tum / "camera.txt").string();
  const Sequence seq = Sequence::open(tum, options);
  CHECK(seq.layout() == SequenceLayout::kTum);
  CHECK(seq.size() == kFrames - 1);  // frame 3's colour is 25 ms off
  CHECK(seq.unmatched_frames() == 1);
  CHECK(seq.pose_source(2) == (tum / "groundtruth.txt").string() + " line 10");
  options.max_time_diff = 0.05;
  const Sequence all = Sequence::open(tum, options);
  CHECK(all.unmatched_frames() == 0);
  require_same_frames(all, 0.0, 1e-12);  // mm * 5 / 5000 is exact; R -> q -> R to rounding

  CHECK(error_of([&] { Sequence::open(tum); }) ==
        tum.string() +
            ": TUM camera unknown (the folder name names no freiburg1/2/3): give --tum-camera "
            "fr1|fr2|fr3 or a 3x3 intrinsics file");
  options.tum_camera = "fr3";
  CHECK(Sequence::open(tum, options).depth_intrinsics().fx == 535.4);

  // Through the CLI: the note, the frames left out, and the map of the ScanNet original.
  const std::string camera = " --tum-camera " + q(tum / "camera.txt");
  const CommandResult r = reconstruct(tum, "layouts_tum_out", camera);
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.err ==
        "note: " + tum.string() +
            ": 1 depth frames have no colour image or pose within 0.02 s and are left out\n");
  CHECK(read_json(scratch_root() / "layouts_tum_out" / "report.json")["layout"] == "tum");
  REQUIRE(reconstruct(tum, "layouts_tum_all", camera + " --max-time-diff 0.05").exit_code == 0);
  REQUIRE(reconstruct(scannet_room(), "layouts_scannet_out").exit_code == 0);
  const double ratio =
      double(observed_voxels("layouts_tum_all")) / observed_voxels("layouts_scannet_out");
  CHECK(ratio == Approx(1.0).margin(1e-3));

  write_text(tum / "groundtruth.txt", "# header\n1.0 0 0 0 0 0 0\n");
  CHECK(error_of([&] { Sequence::open(tum, options); }) ==
        (tum / "groundtruth.txt").string() +
            ": line 2: expected 8 numbers (timestamp tx ty tz qx qy qz qw), found 7");
  write_text(tum / "rgb.txt", "1.0\n");
  CHECK(error_of([&] { Sequence::open(tum, options); }) ==
        (tum / "rgb.txt").string() + ": line 1: expected 'timestamp filename'");
}

TEST_CASE("Replica (NICE-SLAM): results/ frames, traj.txt rows, cam_params.json, depth / 6553.5") {
  const fs::path replica = replica_room();
  const Sequence seq = Sequence::open(replica);
  CHECK(seq.layout() == SequenceLayout::kReplica);
  CHECK(seq.depth_path(4) == replica / "results" / "depth000004.png");
  CHECK(seq.pose_source(4) == (replica / "traj.txt").string() + " line 5");
  require_same_frames(seq, 0.5 / 6553.5 + 1e-6, 0.0);  // half a Replica depth unit
  const CommandResult r = reconstruct(replica, "layouts_replica_out");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  REQUIRE(reconstruct(scannet_room(), "layouts_scannet_out2").exit_code == 0);
  const double ratio =
      double(observed_voxels("layouts_replica_out")) / observed_voxels("layouts_scannet_out2");
  CHECK(ratio == Approx(1.0).margin(0.01));

  fs::remove(replica / "cam_params.json");  // NICE-SLAM's Replica camera
  CHECK(Sequence::open(replica).depth_intrinsics().fx == 600.0);
  write_text(replica / "traj.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0\n");
  CHECK(error_of([&] { Sequence::open(replica); }) ==
        (replica / "traj.txt").string() +
            ": line 2: expected 16 numbers (a row-major 4x4), found 3");
  write_text(replica / "traj.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n");
  CHECK(error_of([&] { Sequence::open(replica); }) ==
        (replica / "traj.txt").string() + ": holds 1 poses, frame 5 needs line 6");
}

TEST_CASE("Redwood / Open3D: sorted color/ and depth/, a .log trajectory, camera_intrinsic.json") {
  const fs::path redwood = redwood_room();
  const Sequence seq = Sequence::open(redwood);
  CHECK(seq.layout() == SequenceLayout::kRedwood);
  CHECK(seq.pose_source(1) == (redwood / "trajectory.log").string() + " line 6");
  require_same_frames(seq, 0.0, 0.0);
  const CommandResult r = reconstruct(redwood, "layouts_redwood_out");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  REQUIRE(reconstruct(scannet_room(), "layouts_scannet_out3").exit_code == 0);
  CHECK(read_text(scratch_root() / "layouts_redwood_out" / "mesh.ply") ==
        read_text(scratch_root() / "layouts_scannet_out3" / "mesh.ply"));

  const std::string log = read_text(redwood / "trajectory.log");
  write_text(redwood / "trajectory.log", log.substr(0, log.rfind("\n", log.size() - 2) + 1));
  CHECK(error_of([&] { Sequence::open(redwood); }) ==
        (redwood / "trajectory.log").string() +
            ": line 26: the trajectory ends inside this frame's 4x4");
  fs::remove(redwood / "trajectory.log");
  CHECK_THAT(error_of([&] { Sequence::open(redwood); }),
             Catch::StartsWith(redwood.string() + ": unknown sequence layout"));
  write_text(redwood / "trajectory.log", log);
  fs::remove(redwood / "camera_intrinsic.json");
  CHECK(error_of([&] { Sequence::open(redwood); }) ==
        (redwood / "camera_intrinsic.json").string() +
            ": camera intrinsics are missing (Open3D PinholeCameraIntrinsic JSON)");
}
