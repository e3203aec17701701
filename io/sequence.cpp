#include "io/sequence.h"

#include <algorithm>
#include <cctype>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "io/image.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {

// Parses "123" from names like "123.png" (ScanNet) or "frame-000123.depth.png" (7-Scenes).
std::optional<int> number_in(const std::string& name, const std::string& prefix,
                             const std::string& suffix) {
  if (name.size() <= prefix.size() + suffix.size()) return std::nullopt;
  if (name.compare(0, prefix.size(), prefix) != 0) return std::nullopt;
  if (name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) return std::nullopt;
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.empty() || digits.size() > 9 ||
      !std::all_of(digits.begin(), digits.end(), [](unsigned char c) { return std::isdigit(c); }))
    return std::nullopt;
  return std::stoi(digits);
}

std::vector<int> list_numbers(const fs::path& dir, const std::string& prefix,
                              const std::string& suffix) {
  std::vector<int> numbers;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (auto n = number_in(entry.path().filename().string(), prefix, suffix)) numbers.push_back(*n);
  }
  std::sort(numbers.begin(), numbers.end());
  return numbers;
}

// Depth pixel ray -> colour pixel through both intrinsics (co-located cameras).
void color_maps(const Intrinsics& depth_k, const Intrinsics& color_k, cv::Mat& map_x,
                cv::Mat& map_y) {
  map_x.create(depth_k.height, depth_k.width, CV_32F);
  map_y.create(depth_k.height, depth_k.width, CV_32F);
  for (int v = 0; v < depth_k.height; ++v)
    for (int u = 0; u < depth_k.width; ++u) {
      map_x.at<float>(v, u) =
          static_cast<float>((u - depth_k.cx) / depth_k.fx * color_k.fx + color_k.cx);
      map_y.at<float>(v, u) =
          static_cast<float>((v - depth_k.cy) / depth_k.fy * color_k.fy + color_k.cy);
    }
}

// The files of `dir` with one of the extensions, sorted by name.
std::vector<fs::path> files_with(const fs::path& dir,
                                 std::initializer_list<const char*> extensions) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string ext = e.path().extension().string();
    for (const char* x : extensions)
      if (e.is_regular_file() && ext == x) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

const char* to_string(SequenceLayout layout) {
  switch (layout) {
    case SequenceLayout::kScanNet:
      return "scannet";
    case SequenceLayout::kSevenScenes:
      return "7scenes";
    case SequenceLayout::kTum:
      return "tum";
    case SequenceLayout::kReplica:
      return "replica";
    case SequenceLayout::kRedwood:
      return "redwood";
  }
  return "?";
}

Sequence Sequence::open(const fs::path& dir, const SequenceOptions& options) {
  if (!fs::is_directory(dir))
    throw MissingInputError(dir.string(), "sequence directory does not exist");
  Sequence s;
  s.root_ = dir;
  if (fs::is_directory(dir / "depth") && fs::is_directory(dir / "pose")) {
    s.layout_ = SequenceLayout::kScanNet;
    s.numbers_ = list_numbers(dir / "depth", "", ".png");
    const fs::path kd = dir / "intrinsic" / "intrinsic_depth.txt";
    const fs::path kc = dir / "intrinsic" / "intrinsic_color.txt";
    if (!fs::exists(kd)) throw MissingInputError(kd.string(), "depth intrinsics are missing");
    s.depth_k_ = read_intrinsics_matrix(kd.string());
    s.color_k_ = fs::exists(kc) ? read_intrinsics_matrix(kc.string()) : s.depth_k_;
    s.has_color_ = fs::is_directory(dir / "color");
  } else if (fs::exists(dir / "camera-intrinsics.txt") ||
             !list_numbers(dir, "frame-", ".depth.png").empty()) {
    s.layout_ = SequenceLayout::kSevenScenes;
    s.numbers_ = list_numbers(dir, "frame-", ".depth.png");
    const fs::path k = dir / "camera-intrinsics.txt";
    if (!fs::exists(k)) throw MissingInputError(k.string(), "camera intrinsics are missing");
    s.depth_k_ = read_intrinsics_matrix(k.string());
    s.color_k_ = s.depth_k_;
    s.has_color_ = !list_numbers(dir, "frame-", ".color.jpg").empty() ||
                   !list_numbers(dir, "frame-", ".color.png").empty();
  } else if (fs::exists(dir / "depth.txt") && fs::exists(dir / "rgb.txt")) {
    s.open_tum(options);
  } else if (fs::is_directory(dir / "results") && fs::exists(dir / "traj.txt")) {
    s.open_replica();
  } else if (fs::is_directory(dir / "depth") &&
             (fs::is_directory(dir / "color") || fs::is_directory(dir / "image")) &&
             !files_with(dir, {".log"}).empty()) {
    s.open_redwood();
  } else {
    throw InputError(dir.string(),
                     "unknown sequence layout (expected ScanNet depth/ pose/ intrinsic/ folders, "
                     "7-Scenes frame-NNNNNN.depth.png files, TUM rgb.txt + depth.txt, Replica "
                     "results/ + traj.txt, or Redwood color/ + depth/ + a .log trajectory)");
  }
  if (s.numbers_.empty()) throw InputError(dir.string(), "sequence holds no depth frames");
  // Image sizes from the first readable headers, so load() needs no state of its own (frames
  // may load concurrently); the colour intrinsics refer to the colour images' size, learnt even
  // when colour is not integrated, as label images map through them.
  for (int n : s.numbers_) {
    if (const auto size = image_size(s.depth_path(n).string())) {
      s.depth_k_.width = size->width;
      s.depth_k_.height = size->height;
      break;
    }
  }
  if (s.has_color_) {
    for (int n : s.numbers_) {
      if (const auto size = image_size(s.color_path(n).string())) {
        s.color_k_.width = size->width;
        s.color_k_.height = size->height;
        break;
      }
    }
  }
  if (s.depth_k_.width > 0 && s.color_k_.width > 0 && !s.same_camera())
    color_maps(s.depth_k_, s.color_k_, s.color_map_x_, s.color_map_y_);
  return s;
}

bool Sequence::same_camera() const {
  return color_k_.width == depth_k_.width && color_k_.height == depth_k_.height &&
         color_k_.fx == depth_k_.fx && color_k_.fy == depth_k_.fy && color_k_.cx == depth_k_.cx &&
         color_k_.cy == depth_k_.cy;
}

fs::path Sequence::depth_path(int n) const {
  if (!depth_files_.empty()) return depth_files_.at(static_cast<std::size_t>(n));
  if (layout_ == SequenceLayout::kReplica) {
    char name[64];
    std::snprintf(name, sizeof(name), "depth%06d.png", n);
    return root_ / "results" / name;
  }
  if (layout_ == SequenceLayout::kScanNet) return root_ / "depth" / (std::to_string(n) + ".png");
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.depth.png", n);
  return root_ / name;
}

fs::path Sequence::color_path(int n) const {
  if (!color_files_.empty()) return color_files_.at(static_cast<std::size_t>(n));
  if (layout_ == SequenceLayout::kReplica) {
    char name[64];
    std::snprintf(name, sizeof(name), "frame%06d.jpg", n);
    return root_ / "results" / name;
  }
  if (layout_ == SequenceLayout::kScanNet) return root_ / "color" / (std::to_string(n) + ".jpg");
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.color.jpg", n);
  fs::path p = root_ / name;
  if (!fs::exists(p)) {
    std::snprintf(name, sizeof(name), "frame-%06d.color.png", n);
    if (fs::exists(root_ / name)) p = root_ / name;
  }
  return p;
}

fs::path Sequence::pose_path(int n) const {
  if (!trajectory_.empty()) return trajectory_file_;
  if (layout_ == SequenceLayout::kScanNet) return root_ / "pose" / (std::to_string(n) + ".txt");
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.pose.txt", n);
  return root_ / name;
}

std::string Sequence::pose_source(int n) const {
  if (trajectory_.empty()) return pose_path(n).string();
  return trajectory_file_.string() + " line " +
         std::to_string(trajectory_.at(static_cast<std::size_t>(n)).line);
}

FrameData Sequence::load(std::size_t i, bool with_color) const {
  FrameData f;
  f.number = numbers_.at(i);
  f.pose = trajectory_.empty() ? read_pose(pose_path(f.number).string())
                               : trajectory_.at(static_cast<std::size_t>(f.number)).pose;
  f.depth = read_depth(depth_path(f.number).string(), depth_units_per_metre_, depth_k_.width,
                       depth_k_.height);
  if (with_color) {
    const fs::path cp = color_path(f.number);
    cv::Mat color = read_color_rgb(cp.string());
    if (color.cols != color_k_.width || color.rows != color_k_.height)
      throw InputError(cp.string(), "colour image changed size within the sequence");
    if (depth_k_.width == 0 || color_map_x_.empty()) {
      // No readable depth header at open() (every depth file was broken then): same camera.
      f.color = color;
    } else {
      cv::remap(color, f.color, color_map_x_, color_map_y_, cv::INTER_LINEAR,
                cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
    }
  }
  return f;
}

namespace {

// Index of the entry of `sorted` (by timestamp) nearest to t, or -1 when none is within max_diff.
template <typename T>
long nearest(const std::vector<T>& sorted, double t, double max_diff) {
  auto it = std::lower_bound(sorted.begin(), sorted.end(), t,
                             [](const T& e, double x) { return e.timestamp < x; });
  long best = -1;
  double best_diff = max_diff;
  for (auto c : {it, it == sorted.begin() ? it : it - 1}) {
    if (c == sorted.end()) continue;
    const double diff = std::abs(c->timestamp - t);
    if (diff <= best_diff) best = c - sorted.begin(), best_diff = diff;
  }
  return best;
}

// The Freiburg Kinects' calibrated intrinsics (TUM RGB-D benchmark), depth registered to colour.
Intrinsics tum_camera(const fs::path& dir, const std::string& name) {
  std::string which = name;
  if (which.empty()) {
    const std::string folder = fs::absolute(dir).lexically_normal().filename().string();
    for (const char* fr : {"freiburg1", "freiburg2", "freiburg3"})
      if (folder.find(fr) != std::string::npos) which = std::string("fr") + fr[8];
  }
  Intrinsics k;
  if (which == "fr1") {
    k.fx = 517.3, k.fy = 516.5, k.cx = 318.6, k.cy = 255.3;
  } else if (which == "fr2") {
    k.fx = 520.9, k.fy = 521.0, k.cx = 325.1, k.cy = 249.7;
  } else if (which == "fr3") {
    k.fx = 535.4, k.fy = 539.2, k.cx = 320.1, k.cy = 247.6;
  } else if (!which.empty()) {
    k = read_intrinsics_matrix(which);
  } else {
    throw InputError(dir.string(),
                     "TUM camera unknown (the folder name names no freiburg1/2/3): give "
                     "--tum-camera fr1|fr2|fr3 or a 3x3 intrinsics file");
  }
  return k;
}

nlohmann::json read_json_file(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "cannot open file");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path.string(), std::string("malformed JSON: ") + e.what());
  }
}

}  // namespace

void Sequence::open_tum(const SequenceOptions& options) {
  layout_ = SequenceLayout::kTum;
  depth_units_per_metre_ = 5000;
  depth_k_ = tum_camera(root_, options.tum_camera);
  color_k_ = depth_k_;
  const std::vector<TimedFile> depth = read_tum_file_list(root_ / "depth.txt");
  const std::vector<TimedFile> rgb = read_tum_file_list(root_ / "rgb.txt");
  trajectory_file_ = root_ / "groundtruth.txt";
  const std::vector<TrajectoryPose> poses = read_tum_trajectory(trajectory_file_);
  for (const TimedFile& d : depth) {
    const long c = nearest(rgb, d.timestamp, options.max_time_diff);
    const long p = nearest(poses, d.timestamp, options.max_time_diff);
    if (c < 0 || p < 0) {
      ++unmatched_frames_;
      continue;
    }
    numbers_.push_back(static_cast<int>(depth_files_.size()));
    depth_files_.push_back(d.file);
    color_files_.push_back(rgb[c].file);
    trajectory_.push_back(poses[p]);
  }
  has_color_ = !rgb.empty();
}

void Sequence::open_replica() {
  layout_ = SequenceLayout::kReplica;
  // NICE-SLAM's Replica camera, unless cam_params.json (beside the scene or in the folder above
  // it, as NICE-SLAM ships it) says otherwise.
  depth_k_.fx = depth_k_.fy = 600.0;
  depth_k_.cx = 599.5, depth_k_.cy = 339.5;
  depth_units_per_metre_ = 6553.5;
  for (const fs::path& params :
       {root_ / "cam_params.json", root_.parent_path() / "cam_params.json"}) {
    if (!fs::exists(params)) continue;
    const nlohmann::json j = read_json_file(params);
    try {
      const nlohmann::json& c = j.at("camera");
      depth_k_.fx = c.at("fx").get<double>(), depth_k_.fy = c.at("fy").get<double>();
      depth_k_.cx = c.at("cx").get<double>(), depth_k_.cy = c.at("cy").get<double>();
      depth_units_per_metre_ = c.at("scale").get<double>();
    } catch (const nlohmann::json::exception& e) {
      throw InputError(params.string(), std::string("expected {\"camera\": {fx, fy, cx, cy, "
                                                    "scale}}: ") +
                                            e.what());
    }
    if (!(depth_k_.fx > 0 && depth_k_.fy > 0 && depth_units_per_metre_ > 0))
      throw InputError(params.string(), "focal lengths and depth scale must be positive");
    break;
  }
  color_k_ = depth_k_;
  numbers_ = list_numbers(root_ / "results", "depth", ".png");
  trajectory_file_ = root_ / "traj.txt";
  trajectory_ = read_matrix_per_line(trajectory_file_);
  if (!numbers_.empty() && static_cast<std::size_t>(numbers_.back()) >= trajectory_.size())
    throw InputError(trajectory_file_.string(),
                     "holds " + std::to_string(trajectory_.size()) + " poses, frame " +
                         std::to_string(numbers_.back()) + " needs line " +
                         std::to_string(numbers_.back() + 1));
  has_color_ = !list_numbers(root_ / "results", "frame", ".jpg").empty();
}

void Sequence::open_redwood() {
  layout_ = SequenceLayout::kRedwood;
  const fs::path k = root_ / "camera_intrinsic.json";
  if (!fs::exists(k))
    throw MissingInputError(k.string(),
                            "camera intrinsics are missing (Open3D PinholeCameraIntrinsic JSON)");
  const nlohmann::json j = read_json_file(k);
  try {
    const std::vector<double> m = j.at("intrinsic_matrix").get<std::vector<double>>();
    if (m.size() != 9) throw InputError(k.string(), "intrinsic_matrix must hold 9 numbers");
    depth_k_.fx = m[0], depth_k_.fy = m[4], depth_k_.cx = m[6], depth_k_.cy = m[7];  // column-major
  } catch (const nlohmann::json::exception& e) {
    throw InputError(k.string(), std::string("expected Open3D's intrinsic_matrix: ") + e.what());
  }
  if (!(depth_k_.fx > 0 && depth_k_.fy > 0))
    throw InputError(k.string(), "intrinsics need positive finite focal lengths");
  color_k_ = depth_k_;
  const fs::path color_dir = fs::is_directory(root_ / "color") ? root_ / "color" : root_ / "image";
  depth_files_ = files_with(root_ / "depth", {".png"});
  color_files_ = files_with(color_dir, {".jpg", ".png"});
  const std::vector<fs::path> logs = files_with(root_, {".log"});
  if (logs.size() != 1)
    throw InputError(root_.string(), logs.empty() ? "Redwood layout without a .log trajectory"
                                                  : "more than one .log trajectory; keep one");
  trajectory_file_ = logs.front();
  trajectory_ = read_log_trajectory(trajectory_file_);
  if (!color_files_.empty() && color_files_.size() != depth_files_.size())
    throw InputError(color_dir.string(), std::to_string(color_files_.size()) +
                                             " colour images for " +
                                             std::to_string(depth_files_.size()) + " depth images");
  if (trajectory_.size() != depth_files_.size())
    throw InputError(trajectory_file_.string(), std::to_string(trajectory_.size()) + " poses for " +
                                                    std::to_string(depth_files_.size()) +
                                                    " depth images");
  for (std::size_t i = 0; i < depth_files_.size(); ++i) numbers_.push_back(static_cast<int>(i));
  has_color_ = !color_files_.empty();
}

}  // namespace pvdb
