#pragma once
// Writers of tiny on-disk inputs for reader and CLI tests: ScanNet-export and 7-Scenes sequences
// (uint16 mm depth PNG, colour JPG, 4x4 poses, 3x3/4x4 intrinsics), COCO panoptic PNG + JSON,
// a generated box room with two spheres rendered to exact depth by synthetic.h, and a runner of
// shell commands. Everything goes under per-process directories in the system temp dir.
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "io/camera.h"
#include "synthetic.h"

namespace pvdb::testing {
namespace fs = std::filesystem;

// This process's scratch root, <temp>/pvdb_tests/<pid> (so parallel ctest runs never share a
// directory), removed when the process exits.
inline const fs::path& scratch_root() {
  struct Root {
    fs::path path = fs::temp_directory_path() / "pvdb_tests" / std::to_string(::getpid());
    ~Root() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  };
  static const Root root;
  return root.path;
}

// An empty directory <scratch root>/<name> (removed first if it exists).
inline fs::path fresh_dir(const std::string& name) {
  const fs::path dir = scratch_root() / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

inline void write_text(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

inline std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Rows of a matrix, one per line, numbers at full precision.
inline std::string matrix_text(const Eigen::MatrixXd& m) {
  std::ostringstream s;
  s.precision(17);
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = 0; c < m.cols(); ++c) s << (c ? " " : "") << m(r, c);
    s << "\n";
  }
  return s.str();
}

// K as a 3x3 (7-Scenes) or 4x4 (ScanNet) matrix text.
inline std::string intrinsics_text(const Intrinsics& k, bool four_by_four) {
  Eigen::MatrixXd m = Eigen::MatrixXd::Identity(four_by_four ? 4 : 3, four_by_four ? 4 : 3);
  m(0, 0) = k.fx;
  m(0, 2) = k.cx;
  m(1, 1) = k.fy;
  m(1, 2) = k.cy;
  return matrix_text(m);
}

// Writes an image (colour given in RGB order) and fails loudly when OpenCV cannot.
inline void write_image(const fs::path& path, const cv::Mat& image, bool rgb_order) {
  fs::create_directories(path.parent_path());
  cv::Mat out = image;
  if (rgb_order && image.channels() == 3) cv::cvtColor(image, out, cv::COLOR_RGB2BGR);
  const std::vector<int> params{cv::IMWRITE_JPEG_QUALITY, 100};
  if (!cv::imwrite(path.string(), out, params))
    throw std::runtime_error("cannot write " + path.string());
}

// CV_32F metres -> uint16 millimetre PNG (rounded; 0 stays 0).
inline void write_depth_png(const fs::path& path, const cv::Mat& metres) {
  cv::Mat mm(metres.rows, metres.cols, CV_16U);
  for (int v = 0; v < metres.rows; ++v)
    for (int u = 0; u < metres.cols; ++u)
      mm.at<std::uint16_t>(v, u) = static_cast<std::uint16_t>(
          std::lround(std::min(65.534f, metres.at<float>(v, u)) * 1000.0f));
  write_image(path, mm, false);
}

enum class Layout { kScanNet, kSevenScenes };

// File paths of frame `n` in `dir` for either layout (colour is always .jpg).
inline fs::path depth_file(const fs::path& dir, Layout layout, int n) {
  char name[64];
  if (layout == Layout::kScanNet) return dir / "depth" / (std::to_string(n) + ".png");
  std::snprintf(name, sizeof(name), "frame-%06d.depth.png", n);
  return dir / name;
}
inline fs::path color_file(const fs::path& dir, Layout layout, int n) {
  char name[64];
  if (layout == Layout::kScanNet) return dir / "color" / (std::to_string(n) + ".jpg");
  std::snprintf(name, sizeof(name), "frame-%06d.color.jpg", n);
  return dir / name;
}
inline fs::path pose_file(const fs::path& dir, Layout layout, int n) {
  char name[64];
  if (layout == Layout::kScanNet) return dir / "pose" / (std::to_string(n) + ".txt");
  std::snprintf(name, sizeof(name), "frame-%06d.pose.txt", n);
  return dir / name;
}

// Intrinsics files: ScanNet writes intrinsic/intrinsic_depth.txt (+ intrinsic_color.txt when
// `color` is given) as 4x4; 7-Scenes writes camera-intrinsics.txt as 3x3.
inline void write_intrinsics(const fs::path& dir, Layout layout, const Intrinsics& depth,
                             const Intrinsics* color = nullptr) {
  if (layout == Layout::kSevenScenes) {
    write_text(dir / "camera-intrinsics.txt", intrinsics_text(depth, false));
    return;
  }
  write_text(dir / "intrinsic" / "intrinsic_depth.txt", intrinsics_text(depth, true));
  if (color) write_text(dir / "intrinsic" / "intrinsic_color.txt", intrinsics_text(*color, true));
}

// One frame: depth (CV_32F metres), colour (CV_8UC3 RGB, skipped when empty), pose text.
inline void write_frame(const fs::path& dir, Layout layout, int n, const cv::Mat& depth,
                        const cv::Mat& color_rgb, const std::string& pose_text) {
  if (layout == Layout::kScanNet) fs::create_directories(dir / "pose");
  write_depth_png(depth_file(dir, layout, n), depth);
  if (!color_rgb.empty()) write_image(color_file(dir, layout, n), color_rgb, true);
  write_text(pose_file(dir, layout, n), pose_text);
}

// Copies the first `keep` bytes of a file over itself (a truncated download).
inline void truncate_file(const fs::path& path, std::size_t keep) {
  const std::string bytes = read_text(path);
  write_text(path, bytes.substr(0, keep));
}

// COCO panoptic: segment id -> RGB (R + 256 G + 65536 B), written as DIR/N.png + DIR/N.json.
inline cv::Mat panoptic_rgb(const cv::Mat& ids) {
  cv::Mat rgb(ids.rows, ids.cols, CV_8UC3);
  for (int v = 0; v < ids.rows; ++v)
    for (int u = 0; u < ids.cols; ++u) {
      const int id = ids.at<int>(v, u);
      rgb.at<cv::Vec3b>(v, u) = cv::Vec3b(id & 255, (id >> 8) & 255, (id >> 16) & 255);
    }
  return rgb;
}
inline void write_panoptic_frame(const fs::path& dir, int n, const cv::Mat& ids,
                                 const std::string& json) {
  write_image(dir / (std::to_string(n) + ".png"), panoptic_rgb(ids), true);
  write_text(dir / (std::to_string(n) + ".json"), json);
}

// The generated scene: a 4 x 4 x 2.5 m box room (id 1) with two spheres (ids 2 and 3).
inline std::vector<Primitive> room_scene() {
  Primitive room{Primitive::kBox, Eigen::Vector3d(-2, -2, 0), Eigen::Vector3d(2, 2, 2.5), 1};
  Primitive a{Primitive::kSphere, Eigen::Vector3d(1.0, 0.45, 0.7), Eigen::Vector3d(0.3, 0, 0), 2};
  Primitive b{Primitive::kSphere, Eigen::Vector3d(1.1, -0.5, 0.6), Eigen::Vector3d(0.25, 0, 0), 3};
  return {room, a, b};
}

// Pose of frame i of the generated sequence: a short arc around the room centre looking at the
// spheres.
inline Eigen::Matrix4d room_pose(int i) {
  const double a = -0.25 + 0.05 * i;
  return look_at(Eigen::Vector3d(-0.6 * std::cos(a), -0.6 * std::sin(a), 1.3),
                 Eigen::Vector3d(1.0, 0.0, 0.7));
}

// Colour by primitive: room walls a grey ramp over the pixel row, spheres red and green.
inline cv::Mat room_color(const Rendered& r) {
  cv::Mat rgb(r.ids.rows, r.ids.cols, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < r.ids.rows; ++v)
    for (int u = 0; u < r.ids.cols; ++u) {
      const int id = r.ids.at<int>(v, u);
      const auto g = static_cast<unsigned char>(60 + v);
      rgb.at<cv::Vec3b>(v, u) = id == 2   ? cv::Vec3b(220, 30, 30)
                                : id == 3 ? cv::Vec3b(30, 220, 30)
                                          : cv::Vec3b(g, g, g);
    }
  return rgb;
}

// COCO categories for the generated room: wall (1, stuff) and two thing classes (5 chair, 7 table).
inline const char* room_categories_json() {
  return R"({"categories": [{"id": 1, "name": "wall", "isthing": 0},
    {"id": 5, "name": "chair", "isthing": 1}, {"id": 7, "name": "table", "isthing": 1}]})";
}

// Writes `frames` frames of the room in ScanNet layout at width x height (depth intrinsics =
// test_camera). With `panoptic`, also panoptic/N.{png,json} + panoptic_categories.json, segment
// ids changing every frame (as from an image segmenter): room -> wall, sphere 2 -> chair,
// sphere 3 -> table.
inline void write_room_sequence(const fs::path& dir, int frames, int width, int height,
                                bool panoptic) {
  const Intrinsics k = test_camera(width, height);
  write_intrinsics(dir, Layout::kScanNet, k, &k);
  const std::vector<Primitive> scene = room_scene();
  if (panoptic) write_text(dir / "panoptic_categories.json", room_categories_json());
  for (int i = 0; i < frames; ++i) {
    const Eigen::Matrix4d pose = room_pose(i);
    const Rendered r = render(scene, k, pose);
    write_frame(dir, Layout::kScanNet, i, r.depth, room_color(r), matrix_text(pose));
    if (!panoptic) continue;
    const int base = 1000 + 37 * i;  // per-frame ids, nothing links them across frames
    cv::Mat ids(r.ids.rows, r.ids.cols, CV_32S, cv::Scalar(0));
    for (int v = 0; v < ids.rows; ++v)
      for (int u = 0; u < ids.cols; ++u)
        if (r.ids.at<int>(v, u) > 0) ids.at<int>(v, u) = base + r.ids.at<int>(v, u);
    write_panoptic_frame(dir / "panoptic", i, ids,
                         "{\"segments_info\": [{\"id\": " + std::to_string(base + 1) +
                             ", \"category_id\": 1}, {\"id\": " + std::to_string(base + 2) +
                             ", \"category_id\": 5, \"score\": 0.9}, {\"id\": " +
                             std::to_string(base + 3) + ", \"category_id\": 7}]}");
  }
}

// Result of running a shell command: exit code (-1 when it did not exit normally) and output.
struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs `command` through the shell, capturing stdout and stderr in files under `scratch`.
inline CommandResult run_command(const std::string& command, const fs::path& scratch) {
  fs::create_directories(scratch);
  const fs::path out = scratch / "stdout.txt", err = scratch / "stderr.txt";
  const int status =
      std::system((command + " >'" + out.string() + "' 2>'" + err.string() + "'").c_str());
  CommandResult r;
  if (status != -1 && WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  r.out = read_text(out);
  r.err = read_text(err);
  return r;
}

// A path quoted for the shell.
inline std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

inline nlohmann::json read_json(const fs::path& path) {
  return nlohmann::json::parse(read_text(path));
}

#ifdef PVDB_CLI
// Runs `panopticvdb ARGS`, output captured under `scratch`.
inline CommandResult cli(const std::string& args, const fs::path& scratch) {
  return run_command(std::string("'") + PVDB_CLI + "' " + args, scratch);
}
#endif

}  // namespace pvdb::testing
