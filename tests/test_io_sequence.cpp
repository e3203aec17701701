// Sequence readers: layout detection, frame numbers with gaps, intrinsics, depth units, colour
// remapped from another resolution, poses, and one test per kind of broken input.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "fixtures.h"
#include "input_error.h"
#include "io/camera.h"
#include "io/error.h"
#include "io/image.h"
#include "io/pose.h"
#include "io/sequence.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

Eigen::Matrix4d translation(double x, double y, double z) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
  return T;
}

cv::Mat flat_depth(int w, int h, float metres) { return cv::Mat(h, w, CV_32F, cv::Scalar(metres)); }

// A valid ScanNet sequence of 40x30 frames with the given numbers, depth 2 m, poses x = number.
fs::path scannet_sequence(const std::string& name, const std::vector<int>& numbers) {
  const fs::path dir = fresh_dir(name);
  const Intrinsics k = test_camera(40, 30);
  write_intrinsics(dir, Layout::kScanNet, k, &k);
  fs::create_directories(dir / "depth");
  fs::create_directories(dir / "pose");
  for (int n : numbers)
    write_frame(dir, Layout::kScanNet, n, flat_depth(40, 30, 2.0f), cv::Mat(),
                matrix_text(translation(n, 0, 0)));
  return dir;
}

}  // namespace

TEST_CASE("ScanNet layout: detected, frame gaps sorted numerically, 4x4 intrinsics, mm depth") {
  const fs::path dir = fresh_dir("seq_scannet");
  Intrinsics k;
  k.fx = 50.5, k.fy = 51.5, k.cx = 19.25, k.cy = 14.75;
  write_intrinsics(dir, Layout::kScanNet, k, &k);
  for (int n : {10, 0, 3}) {
    cv::Mat mm(30, 40, CV_16U, cv::Scalar(2000 + n));
    mm.at<std::uint16_t>(0, 0) = 0;
    mm.at<std::uint16_t>(0, 1) = 65535;
    mm.at<std::uint16_t>(0, 2) = 1234;
    write_image(depth_file(dir, Layout::kScanNet, n), mm, false);
    write_text(pose_file(dir, Layout::kScanNet, n), matrix_text(translation(n, 2, 3)));
  }
  Sequence seq = Sequence::open(dir);
  CHECK(seq.layout() == SequenceLayout::kScanNet);
  REQUIRE(seq.size() == 3);
  CHECK(seq.frame_number(0) == 0);
  CHECK(seq.frame_number(1) == 3);
  CHECK(seq.frame_number(2) == 10);  // numeric order, not "10" < "3"
  CHECK(seq.depth_intrinsics().fx == 50.5);
  CHECK(seq.depth_intrinsics().fy == 51.5);
  CHECK(seq.depth_intrinsics().cx == 19.25);
  CHECK(seq.depth_intrinsics().cy == 14.75);
  CHECK(seq.depth_intrinsics().width == 40);  // from the first depth file's header
  CHECK(seq.depth_intrinsics().height == 30);

  const FrameData f = seq.load(2, false);
  CHECK(f.number == 10);
  REQUIRE(f.depth.type() == CV_32F);
  CHECK(f.depth.at<float>(0, 0) == 0.0f);
  CHECK(f.depth.at<float>(0, 1) == 0.0f);  // 65535 is invalid
  CHECK(f.depth.at<float>(0, 2) == Approx(1.234f));
  CHECK(f.depth.at<float>(29, 39) == Approx(2.010f));
  CHECK(f.color.empty());
  CHECK(f.pose.status == PoseStatus::kValid);
  CHECK(f.pose.camera_to_world(0, 3) == 10.0);
  CHECK(f.pose.camera_to_world(1, 3) == 2.0);
  CHECK(f.pose.camera_to_world(2, 3) == 3.0);
  CHECK(seq.load(1, false).pose.camera_to_world(0, 3) == 3.0);
}

TEST_CASE("7-Scenes layout: detected, 3x3 intrinsics, gaps, colour on the same camera") {
  const fs::path dir = fresh_dir("seq_7scenes");
  const Intrinsics k = test_camera(40, 30);
  write_intrinsics(dir, Layout::kSevenScenes, k);
  cv::Mat color(30, 40, CV_8UC3, cv::Scalar(200, 100, 50));  // RGB
  for (int n : {0, 1, 5})
    write_frame(dir, Layout::kSevenScenes, n, flat_depth(40, 30, 1.5f), color,
                matrix_text(translation(0, n, 0)));
  Sequence seq = Sequence::open(dir);
  CHECK(seq.layout() == SequenceLayout::kSevenScenes);
  REQUIRE(seq.size() == 3);
  CHECK(seq.frame_number(2) == 5);
  CHECK(seq.depth_intrinsics().fx == Approx(k.fx));
  CHECK(seq.depth_intrinsics().cx == Approx(k.cx));
  CHECK(seq.depth_intrinsics().cy == Approx(k.cy));
  CHECK(seq.depth_path(5) == dir / "frame-000005.depth.png");
  const FrameData f = seq.load(2, true);
  CHECK(f.pose.camera_to_world(1, 3) == 5.0);
  CHECK(f.depth.at<float>(15, 20) == Approx(1.5f));
  REQUIRE(f.color.type() == CV_8UC3);
  REQUIRE(f.color.size() == f.depth.size());
  const cv::Vec3b c = f.color.at<cv::Vec3b>(15, 20);
  CHECK(std::abs(c[0] - 200) <= 2);  // RGB order kept
  CHECK(std::abs(c[1] - 100) <= 2);
  CHECK(std::abs(c[2] - 50) <= 2);
}

TEST_CASE("Depth-only sequences: no color/ folder or no frame-*.color.* files") {
  const fs::path scannet = scannet_sequence("seq_depth_only_scannet", {0, 1});
  CHECK_FALSE(Sequence::open(scannet).has_color());
  write_image(color_file(scannet, Layout::kScanNet, 1), cv::Mat(30, 40, CV_8UC3), true);
  CHECK(Sequence::open(scannet).has_color());  // colour 0 missing: loading it is an error

  const fs::path seven = fresh_dir("seq_depth_only_7scenes");
  write_intrinsics(seven, Layout::kSevenScenes, test_camera(40, 30));
  for (int n : {0, 1})
    write_frame(seven, Layout::kSevenScenes, n, flat_depth(40, 30, 1.5f), cv::Mat(),
                matrix_text(Eigen::Matrix4d::Identity()));
  Sequence seq = Sequence::open(seven);
  CHECK_FALSE(seq.has_color());
  CHECK(seq.color_intrinsics().width == 0);
  CHECK(seq.load(1, false).color.empty());
  write_image(seven / "frame-000001.color.png", cv::Mat(30, 40, CV_8UC3), true);
  CHECK(Sequence::open(seven).has_color());
}

TEST_CASE("Intrinsics: 3x3 and 4x4 files, scaled() keeps pixel edges") {
  const fs::path dir = fresh_dir("seq_intrinsics");
  write_text(dir / "k3.txt", "585 0 320\n0 586 240\n0 0 1\n");
  write_text(dir / "k4.txt", "571.62 0 319.5 0\n0 572.5 239.5 0\n0 0 1 0\n0 0 0 1\n");
  const Intrinsics k3 = read_intrinsics_matrix((dir / "k3.txt").string());
  CHECK(k3.fx == 585);
  CHECK(k3.fy == 586);
  CHECK(k3.cx == 320);
  CHECK(k3.cy == 240);
  const Intrinsics k4 = read_intrinsics_matrix((dir / "k4.txt").string());
  CHECK(k4.fx == 571.62);
  CHECK(k4.fy == 572.5);
  CHECK(k4.cx == 319.5);
  CHECK(k4.cy == 239.5);

  Intrinsics k = k3;
  k.width = 640;
  k.height = 480;
  const Intrinsics h = k.scaled(0.5);
  CHECK(h.width == 320);
  CHECK(h.height == 240);
  CHECK(h.fx == 292.5);
  CHECK(h.fy == 293);
  CHECK(h.cx == 159.75);  // (320 + 0.5) / 2 - 0.5
  CHECK(h.cy == 119.75);
  const Intrinsics d = k.scaled(0.1);
  CHECK(d.width == 64);
  CHECK(d.height == 48);
  CHECK(d.cx == Approx(31.55));  // 320.5 * 0.1 - 0.5
  const Intrinsics back = h.scaled(2.0);
  CHECK(back.cx == Approx(k.cx));
  CHECK(back.fx == Approx(k.fx));
}

TEST_CASE("Colour at 2x the depth resolution lands on the right depth pixels") {
  // Depth 40x30; blocks of 4x4 depth pixels get grey levels that differ strongly from their
  // neighbours (a checkerboard of 0 / 150 plus a ramp), so a one-pixel misregistration breaks the
  // check. Grey, because JPEG blurs chroma across block edges even at quality 100.
  const Intrinsics kd = test_camera(40, 30);
  auto block_color = [](int bx, int by) {
    const auto g = static_cast<unsigned char>(((bx + by) % 2) * 150 + 6 * bx + 3 * by);
    return cv::Vec3b(g, g, g);
  };
  // The colour camera: the depth camera at 2x, optionally with its principal point moved.
  for (double shift : {0.0, 6.0}) {
    DYNAMIC_SECTION("principal point shifted by " << shift << " colour pixels") {
      Intrinsics kc = kd.scaled(2.0);
      kc.cx += shift;
      const fs::path dir = fresh_dir("seq_color2x");
      write_intrinsics(dir, Layout::kScanNet, kd, &kc);
      // Paint every colour pixel with the block of the depth pixel its centre falls in.
      cv::Mat color(kc.height, kc.width, CV_8UC3);
      for (int y = 0; y < kc.height; ++y)
        for (int x = 0; x < kc.width; ++x) {
          const double u = (x - kc.cx) / kc.fx * kd.fx + kd.cx;
          const double v = (y - kc.cy) / kc.fy * kd.fy + kd.cy;
          const int bu = static_cast<int>(std::floor((std::lround(u) + 400) / 4.0)) - 100;
          const int bv = static_cast<int>(std::floor((std::lround(v) + 400) / 4.0)) - 100;
          color.at<cv::Vec3b>(y, x) = block_color(bu + 1, bv + 1);
        }
      write_frame(dir, Layout::kScanNet, 0, flat_depth(40, 30, 1.0f), color,
                  matrix_text(Eigen::Matrix4d::Identity()));
      Sequence seq = Sequence::open(dir);
      const FrameData f = seq.load(0, true);
      CHECK(seq.color_intrinsics().width == 80);
      CHECK(seq.color_intrinsics().height == 60);
      REQUIRE(f.color.size() == f.depth.size());
      int wrong = 0, checked = 0;
      // Depth columns whose colour samples fall inside the colour image.
      const int u_max = shift > 0 ? 36 : 40;
      for (int v = 0; v < 30; ++v)
        for (int u = 0; u < u_max; ++u) {
          const cv::Vec3b want = block_color(u / 4 + 1, v / 4 + 1),
                          got = f.color.at<cv::Vec3b>(v, u);
          ++checked;
          for (int c = 0; c < 3; ++c)
            if (std::abs(want[c] - got[c]) > 16) {
              ++wrong;
              break;
            }
        }
      CHECK(checked >= 36 * 30);
      CHECK(wrong == 0);
      if (shift > 0) {
        // The last depth columns look past the colour image's right edge: black.
        CHECK(f.color.at<cv::Vec3b>(15, 39) == cv::Vec3b(0, 0, 0));
      }
    }
  }
}

TEST_CASE("Poses: -inf and non-rigid matrices are reported, not thrown") {
  const fs::path dir = fresh_dir("seq_pose_status");
  write_text(
      dir / "inf.txt",
      "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n");
  write_text(dir / "nan.txt", "1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  write_text(dir / "scaled.txt", "2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n");
  write_text(dir / "mirror.txt", "-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  write_text(dir / "last_row.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n");
  write_text(dir / "rigid.txt", matrix_text(look_at({1, 2, 3}, {0, 0, 1})));
  CHECK(read_pose((dir / "inf.txt").string()).status == PoseStatus::kNonFinite);
  CHECK(read_pose((dir / "nan.txt").string()).status == PoseStatus::kNonFinite);
  CHECK(read_pose((dir / "scaled.txt").string()).status == PoseStatus::kNonRigid);
  CHECK(read_pose((dir / "mirror.txt").string()).status == PoseStatus::kNonRigid);
  CHECK(read_pose((dir / "last_row.txt").string()).status == PoseStatus::kNonRigid);
  const Pose rigid = read_pose((dir / "rigid.txt").string());
  CHECK(rigid.status == PoseStatus::kValid);
  CHECK(rigid.camera_to_world(2, 3) == 3.0);
  CHECK(std::string(to_string(PoseStatus::kNonFinite)) == "non-finite pose");
  CHECK(std::string(to_string(PoseStatus::kNonRigid)) == "non-rigid pose");

  // Through the sequence: the frame still loads, its status says why it cannot be used.
  const fs::path seq_dir = scannet_sequence("seq_pose_inf", {0, 1});
  write_text(pose_file(seq_dir, Layout::kScanNet, 1), read_text(dir / "inf.txt"));
  Sequence seq = Sequence::open(seq_dir);
  CHECK(seq.load(0, false).pose.status == PoseStatus::kValid);
  const FrameData f = seq.load(1, false);
  CHECK(f.pose.status == PoseStatus::kNonFinite);
  CHECK(f.depth.at<float>(0, 0) == Approx(2.0f));
  write_text(pose_file(seq_dir, Layout::kScanNet, 1), read_text(dir / "scaled.txt"));
  CHECK(seq.load(1, false).pose.status == PoseStatus::kNonRigid);
}

TEST_CASE("Broken sequences: missing directory, unknown layout, missing or bad intrinsics") {
  const fs::path root = fresh_dir("seq_broken_open");
  const fs::path missing = root / "nothing_here";
  CHECK(error_of([&] { Sequence::open(missing); }) ==
        missing.string() + ": sequence directory does not exist");

  const fs::path unknown = root / "unknown";
  write_text(unknown / "readme.txt", "not a sequence\n");
  CHECK_THAT(error_of([&] { Sequence::open(unknown); }),
             Catch::StartsWith(unknown.string() + ": unknown sequence layout"));

  const fs::path scannet = scannet_sequence("seq_broken_k_scannet", {0});
  fs::remove_all(scannet / "intrinsic");
  const fs::path kd = scannet / "intrinsic" / "intrinsic_depth.txt";
  CHECK(error_of([&] { Sequence::open(scannet); }) ==
        kd.string() + ": depth intrinsics are missing");

  const fs::path seven = root / "seven";
  write_frame(seven, Layout::kSevenScenes, 0, flat_depth(8, 6, 1.0f), cv::Mat(),
              matrix_text(Eigen::Matrix4d::Identity()));
  const fs::path k7 = seven / "camera-intrinsics.txt";
  CHECK(error_of([&] { Sequence::open(seven); }) ==
        k7.string() + ": camera intrinsics are missing");

  write_text(k7, "585 0 320\n0 585\n");
  CHECK(error_of([&] { Sequence::open(seven); }) ==
        k7.string() + ": expected a 3x3 or 4x4 intrinsics matrix, found 5 numbers");
  write_text(k7, "585 0 320\n0 585 fx\n0 0 1\n");
  CHECK(error_of([&] { Sequence::open(seven); }) == k7.string() + ": not a number: 'fx'");
  write_text(k7, "0 0 320\n0 585 240\n0 0 1\n");
  CHECK(error_of([&] { Sequence::open(seven); }) ==
        k7.string() + ": intrinsics need positive finite focal lengths");
  write_text(k7, "nan 0 320\n0 585 240\n0 0 1\n");
  CHECK(error_of([&] { Sequence::open(seven); }) ==
        k7.string() + ": intrinsics need positive finite focal lengths");

  const fs::path empty = scannet_sequence("seq_broken_empty", {});
  CHECK(error_of([&] { Sequence::open(empty); }) ==
        empty.string() + ": sequence holds no depth frames");
}

TEST_CASE("Broken frames: missing files, truncated PNG, wrong size, 8-bit depth, bad poses") {
  SECTION("missing depth, pose and colour files") {
    const fs::path dir = scannet_sequence("seq_broken_missing", {0, 1});
    Sequence seq = Sequence::open(dir);
    const fs::path depth1 = depth_file(dir, Layout::kScanNet, 1);
    fs::remove(depth1);  // deleted after the sequence was listed
    CHECK(error_of([&] { seq.load(1, false); }) == depth1.string() + ": file is missing");
    const fs::path pose0 = pose_file(dir, Layout::kScanNet, 0);
    fs::remove(pose0);
    CHECK(error_of([&] { seq.load(0, false); }) == pose0.string() + ": cannot open file");
    write_text(pose0, matrix_text(Eigen::Matrix4d::Identity()));
    CHECK_NOTHROW(seq.load(0, false));
    const fs::path color0 = color_file(dir, Layout::kScanNet, 0);
    CHECK(error_of([&] { seq.load(0, true); }) == color0.string() + ": file is missing");
  }
  SECTION("truncated PNG") {
    const fs::path dir = scannet_sequence("seq_broken_truncated", {0, 1});
    const fs::path depth1 = depth_file(dir, Layout::kScanNet, 1);
    truncate_file(depth1, fs::file_size(depth1) / 2);
    Sequence seq = Sequence::open(dir);
    CHECK_NOTHROW(seq.load(0, false));
    CHECK_THAT(error_of([&] { seq.load(1, false); }),
               Catch::StartsWith(depth1.string() + ": cannot decode image"));
    write_text(depth1, "");
    CHECK_THAT(error_of([&] { seq.load(1, false); }),
               Catch::StartsWith(depth1.string() + ": cannot decode image"));
  }
  SECTION("second frame larger than the first") {
    const fs::path dir = scannet_sequence("seq_broken_size", {0, 1});
    const fs::path depth1 = depth_file(dir, Layout::kScanNet, 1);
    write_depth_png(depth1, flat_depth(48, 30, 2.0f));
    Sequence seq = Sequence::open(dir);
    CHECK_NOTHROW(seq.load(0, false));
    CHECK(error_of([&] { seq.load(1, false); }) ==
          depth1.string() + ": depth is 48x30, expected 40x30");
  }
  SECTION("8-bit depth") {
    const fs::path dir = scannet_sequence("seq_broken_8bit", {0});
    const fs::path depth0 = depth_file(dir, Layout::kScanNet, 0);
    write_image(depth0, cv::Mat(30, 40, CV_8U, cv::Scalar(20)), false);
    Sequence seq = Sequence::open(dir);
    CHECK(error_of([&] { seq.load(0, false); }) ==
          depth0.string() + ": depth must be a single-channel 16-bit PNG in millimetres");
  }
  SECTION("colour image changing size") {
    const fs::path dir = scannet_sequence("seq_broken_color_size", {0, 1});
    write_image(color_file(dir, Layout::kScanNet, 0), cv::Mat(30, 40, CV_8UC3, cv::Scalar(9, 9, 9)),
                true);
    const fs::path color1 = color_file(dir, Layout::kScanNet, 1);
    write_image(color1, cv::Mat(60, 80, CV_8UC3, cv::Scalar(9, 9, 9)), true);
    Sequence seq = Sequence::open(dir);
    CHECK_NOTHROW(seq.load(0, true));
    CHECK(error_of([&] { seq.load(1, true); }) ==
          color1.string() + ": colour image changed size within the sequence");
  }
  SECTION("malformed poses") {
    const fs::path dir = scannet_sequence("seq_broken_pose", {0});
    const fs::path pose0 = pose_file(dir, Layout::kScanNet, 0);
    Sequence seq = Sequence::open(dir);
    write_text(pose0, "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0\n");
    CHECK(error_of([&] { seq.load(0, false); }) ==
          pose0.string() + ": expected a 4x4 pose (16 numbers), found 15");
    write_text(pose0, "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1 0\n");
    CHECK(error_of([&] { seq.load(0, false); }) ==
          pose0.string() + ": expected a 4x4 pose (16 numbers), found 17");
    write_text(pose0, "1 0 0 0\n0 1 0 0\n0 0 1 zero\n0 0 0 1\n");
    CHECK(error_of([&] { seq.load(0, false); }) == pose0.string() + ": not a number: 'zero'");
    write_text(pose0, "1 0 0 0\n0 1 0 0\n0 0 1 0.5m\n0 0 0 1\n");
    CHECK(error_of([&] { seq.load(0, false); }) == pose0.string() + ": not a number: '0.5m'");
    write_text(pose0, "");
    CHECK(error_of([&] { seq.load(0, false); }) ==
          pose0.string() + ": expected a 4x4 pose (16 numbers), found 0");
  }
}
