#include "io/sequence.h"

#include <algorithm>
#include <cctype>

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

}  // namespace

Sequence Sequence::open(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "sequence directory does not exist");
  Sequence s;
  s.root_ = dir;
  if (fs::is_directory(dir / "depth") && fs::is_directory(dir / "pose")) {
    s.layout_ = SequenceLayout::kScanNet;
    s.numbers_ = list_numbers(dir / "depth", "", ".png");
    const fs::path kd = dir / "intrinsic" / "intrinsic_depth.txt";
    const fs::path kc = dir / "intrinsic" / "intrinsic_color.txt";
    if (!fs::exists(kd)) throw InputError(kd.string(), "depth intrinsics are missing");
    s.depth_k_ = read_intrinsics_matrix(kd.string());
    s.color_k_ = fs::exists(kc) ? read_intrinsics_matrix(kc.string()) : s.depth_k_;
    s.has_color_ = fs::is_directory(dir / "color");
  } else if (fs::exists(dir / "camera-intrinsics.txt") ||
             !list_numbers(dir, "frame-", ".depth.png").empty()) {
    s.layout_ = SequenceLayout::kSevenScenes;
    s.numbers_ = list_numbers(dir, "frame-", ".depth.png");
    const fs::path k = dir / "camera-intrinsics.txt";
    if (!fs::exists(k)) throw InputError(k.string(), "camera intrinsics are missing");
    s.depth_k_ = read_intrinsics_matrix(k.string());
    s.color_k_ = s.depth_k_;
    s.has_color_ = !list_numbers(dir, "frame-", ".color.jpg").empty() ||
                   !list_numbers(dir, "frame-", ".color.png").empty();
  } else {
    throw InputError(dir.string(),
                     "unknown sequence layout (expected ScanNet depth/ pose/ intrinsic/ folders "
                     "or 7-Scenes frame-NNNNNN.depth.png files)");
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
  if (layout_ == SequenceLayout::kScanNet) return root_ / "depth" / (std::to_string(n) + ".png");
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.depth.png", n);
  return root_ / name;
}

fs::path Sequence::color_path(int n) const {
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
  if (layout_ == SequenceLayout::kScanNet) return root_ / "pose" / (std::to_string(n) + ".txt");
  char name[64];
  std::snprintf(name, sizeof(name), "frame-%06d.pose.txt", n);
  return root_ / name;
}

FrameData Sequence::load(std::size_t i, bool with_color) const {
  FrameData f;
  f.number = numbers_.at(i);
  f.pose = read_pose(pose_path(f.number).string());
  f.depth = read_depth_mm(depth_path(f.number).string(), depth_k_.width, depth_k_.height);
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

}  // namespace pvdb
