#include "io/point_sequence.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <sstream>

#include "io/error.h"
#include "io/ply.h"
#include "io/pose.h"
#include "io/semantic_kitti.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {

// The number of names like "000123.bin" (digits only before `suffix`).
std::optional<int> number_of(const std::string& name, const std::string& suffix) {
  if (name.size() <= suffix.size() ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return std::nullopt;
  const std::string digits = name.substr(0, name.size() - suffix.size());
  if (digits.size() > 9 ||
      !std::all_of(digits.begin(), digits.end(), [](unsigned char c) { return std::isdigit(c); }))
    return std::nullopt;
  return std::stoi(digits);
}

std::vector<int> list_numbers(const fs::path& dir, const std::string& suffix) {
  std::vector<int> numbers;
  for (const auto& entry : fs::directory_iterator(dir))
    if (auto n = number_of(entry.path().filename().string(), suffix)) numbers.push_back(*n);
  std::sort(numbers.begin(), numbers.end());
  return numbers;
}

std::string read_bytes(const fs::path& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), std::string("cannot open ") + what);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

Eigen::Matrix4d matrix_3x4(const std::vector<double>& v) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[r * 4 + c];
  return m;
}

// KITTI calib.txt: "KEY: numbers" lines; returns Tr (or Tr_velo_to_cam).
Eigen::Matrix4d read_kitti_tr(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "cannot open KITTI calibration (calib.txt is required)");
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string key = line.substr(0, colon);
    key.erase(0, key.find_first_not_of(" \t"));
    if (key != "Tr" && key != "Tr_velo_to_cam") continue;
    std::string bad;
    const auto v = numbers_in(line.substr(colon + 1), bad);
    const std::string at = "line " + std::to_string(number) + ": " + key + " ";
    if (!v) throw InputError(path.string(), at + "holds a non-number '" + bad + "'");
    if (v->size() != 12)
      throw InputError(path.string(),
                       at + "needs 12 numbers (3x4), found " + std::to_string(v->size()));
    const Eigen::Matrix4d tr = matrix_3x4(*v);
    const Pose check = pose_from_matrix(tr);
    if (check.status != PoseStatus::kValid)
      throw InputError(path.string(),
                       at + "is not a rigid transform (" + to_string(check.status) + ")");
    return tr;
  }
  throw InputError(path.string(),
                   "no 'Tr:' or 'Tr_velo_to_cam:' line (velodyne-to-camera transform)");
}

// The raw vertex header lines of a PLY file: does it declare a vertex property `name`?
bool ply_has_vertex_property(const fs::path& path, const std::string& name) {
  std::ifstream in(path, std::ios::binary);
  std::string line, element;
  for (int n = 0; n < 1000 && std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword, a, b;
    words >> keyword >> a >> b;
    if (keyword == "end_header") break;
    if (keyword == "element") element = a;
    if (keyword == "property" && element == "vertex" && a != "list" && b == name) return true;
  }
  return false;
}

void keep_in_range(const Eigen::Vector3f& p, double min_range, double max_range, PointFrameData& f,
                   bool& kept) {
  kept = false;
  if (!p.allFinite()) {
    ++f.non_finite;
    return;
  }
  const double r = p.cast<double>().norm();
  if (r < min_range || (max_range > 0 && r > max_range)) {
    ++f.out_of_range;
    return;
  }
  f.points.push_back(p);
  kept = true;
}

}  // namespace

const char* to_string(PointLayout layout) {
  return layout == PointLayout::kKitti ? "kitti" : "points";
}

PointSegmentation segment_points(const std::vector<std::int32_t>& category,
                                 const std::vector<std::int32_t>& instance,
                                 const std::vector<float>& score, const CategorySet& categories,
                                 const std::string& where) {
  PointSegmentation out;
  const std::size_t n = category.size();
  out.segment_of_point.assign(n, -1);
  std::map<std::pair<int, int>, int> index;  // (category, instance; 0 for stuff) -> segment
  std::size_t unknown = 0, no_instance = 0;
  int first_unknown = 0;
  std::vector<std::pair<int, int>> key_of(n, {0, 0});
  std::vector<char> labelled(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const int c = category[i];
    if (c == 0) continue;
    const Category* cat = categories.find(c);
    if (!cat) {
      if (unknown++ == 0) first_unknown = c;
      continue;
    }
    const int inst = i < instance.size() ? instance[i] : 0;
    if (cat->is_thing && inst == 0) {
      ++no_instance;
      continue;
    }
    key_of[i] = {c, cat->is_thing ? inst : 0};
    labelled[i] = 1;
    index.emplace(key_of[i], 0);
  }
  int next = 0;
  for (auto& [key, s] : index) {
    s = next++;
    Segment segment;
    segment.category_id = key.first;
    segment.is_thing = categories.find(key.first)->is_thing;
    out.segments.push_back(segment);
  }
  std::vector<double> score_sum(out.segments.size(), 0.0);
  std::vector<std::size_t> points(out.segments.size(), 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!labelled[i]) continue;
    const int s = index.at(key_of[i]);
    out.segment_of_point[i] = s;
    ++points[s];
    score_sum[s] += score.empty() ? 1.0 : score[i];
  }
  for (std::size_t s = 0; s < out.segments.size(); ++s)
    out.segments[s].score = static_cast<float>(score_sum[s] / static_cast<double>(points[s]));
  if (unknown > 0)
    out.warnings.push_back(where + ": " + std::to_string(unknown) +
                           " points with category ids not in the category set (first: " +
                           std::to_string(first_unknown) + "), left void");
  if (no_instance > 0)
    out.warnings.push_back(where + ": " + std::to_string(no_instance) +
                           " points of thing categories without an instance id, left void");
  return out;
}

bool PointSequence::detect(const fs::path& dir) {
  return fs::is_directory(dir / "velodyne") ||
         (fs::is_directory(dir / "points") && fs::is_directory(dir / "pose"));
}

PointSequence PointSequence::open(const fs::path& dir, const PointSequenceOptions& options) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "sequence directory does not exist");
  PointSequence s;
  s.root_ = dir;
  if (fs::is_directory(dir / "velodyne")) {
    s.layout_ = PointLayout::kKitti;
    s.numbers_ = list_numbers(dir / "velodyne", ".bin");
    if (s.numbers_.empty())
      throw InputError((dir / "velodyne").string(), "holds no NNNNNN.bin scans");
    s.tr_ = read_kitti_tr(dir / "calib.txt");
    s.poses_file_ = options.poses_file.empty() ? dir / "poses.txt" : fs::path(options.poses_file);
    std::ifstream in(s.poses_file_);
    if (!in) throw InputError(s.poses_file_.string(), "cannot open KITTI poses");
    const Eigen::Matrix4d tr_inv = s.tr_.inverse();
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
      std::string bad;
      const auto v = numbers_in(line, bad);
      const std::string at = "line " + std::to_string(number) + ": ";
      if (!v) throw InputError(s.poses_file_.string(), at + "not a number: '" + bad + "'");
      if (v->empty()) continue;
      if (v->size() != 12)
        throw InputError(s.poses_file_.string(), at + "expected 12 numbers (a 3x4 pose), found " +
                                                     std::to_string(v->size()));
      s.poses_.push_back(pose_from_matrix(tr_inv * matrix_3x4(*v) * s.tr_));
      s.pose_lines_.push_back(number);
    }
    if (s.numbers_.back() >= static_cast<int>(s.poses_.size()))
      throw InputError(s.poses_file_.string(),
                       "holds " + std::to_string(s.poses_.size()) + " poses, but " +
                           s.scan_path(s.numbers_.back()).string() + " needs pose " +
                           std::to_string(s.numbers_.back()));
    s.has_labels_ = fs::is_directory(dir / "labels");
    s.min_range_ = options.min_range >= 0 ? options.min_range : 2.0;
    s.max_range_ = options.max_range >= 0 ? options.max_range : 70.0;
    s.kitti_learning_map_ = options.categories.empty();
    s.categories_ = options.categories.empty() ? semantic_kitti_categories()
                                               : CategorySet::read_json(options.categories);
  } else if (fs::is_directory(dir / "points") && fs::is_directory(dir / "pose")) {
    s.layout_ = PointLayout::kPointCloud;
    s.numbers_ = list_numbers(dir / "points", ".ply");
    if (s.numbers_.empty()) throw InputError((dir / "points").string(), "holds no N.ply scans");
    s.has_labels_ = ply_has_vertex_property(s.scan_path(s.numbers_.front()), "label");
    s.min_range_ = options.min_range >= 0 ? options.min_range : 0.0;
    s.max_range_ = options.max_range >= 0 ? options.max_range : 0.0;
    const fs::path own = dir / "panoptic_categories.json";
    if (!options.categories.empty())
      s.categories_ = CategorySet::read_json(options.categories);
    else if (fs::exists(own))
      s.categories_ = CategorySet::read_json(own.string());
    else
      s.categories_ = semantic_kitti_categories();
  } else {
    throw InputError(
        dir.string(),
        "unknown point-cloud layout (expected KITTI velodyne/ + calib.txt + poses.txt, "
        "or points/ + pose/ folders)");
  }
  if (s.max_range_ > 0 && !(s.max_range_ > s.min_range_))
    throw InputError("--max-range", "must exceed --min-range (or be 0 for no limit)");
  return s;
}

fs::path PointSequence::scan_path(int n) const {
  if (layout_ == PointLayout::kPointCloud) return root_ / "points" / (std::to_string(n) + ".ply");
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.bin", n);
  return root_ / "velodyne" / name;
}

fs::path PointSequence::label_path(int n) const {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.label", n);
  return root_ / "labels" / name;
}

std::string PointSequence::pose_source(int n) const {
  if (layout_ == PointLayout::kPointCloud)
    return (root_ / "pose" / (std::to_string(n) + ".txt")).string();
  return poses_file_.string() + " line " +
         std::to_string(pose_lines_.at(static_cast<std::size_t>(n)));
}

PointFrameData PointSequence::load(std::size_t i, bool with_labels) const {
  const int number = numbers_.at(i);
  return layout_ == PointLayout::kKitti ? load_kitti(number, with_labels)
                                        : load_ply(number, with_labels);
}

PointFrameData PointSequence::load_kitti(int number, bool with_labels) const {
  PointFrameData f;
  f.number = number;
  f.pose = poses_.at(static_cast<std::size_t>(number));
  const fs::path path = scan_path(number);
  const std::string bytes = read_bytes(path, "KITTI scan");
  if (bytes.size() % 16 != 0)
    throw InputError(path.string(), "size of " + std::to_string(bytes.size()) +
                                        " bytes is not a multiple of 16 (float32 x y z "
                                        "reflectance per point)");
  const std::size_t n = bytes.size() / 16;
  std::string labels;
  if (with_labels) {
    const fs::path lp = label_path(number);
    labels = read_bytes(lp, "SemanticKITTI label file");
    if (labels.size() != 4 * n)
      throw InputError(lp.string(),
                       "holds " + std::to_string(labels.size() / 4) +
                           (labels.size() % 4 ? " labels and a partial one" : " labels") +
                           " for the " + std::to_string(n) + " points of " + path.string());
  }
  f.points.reserve(n);
  std::vector<std::int32_t> category, instance;
  std::size_t unmapped = 0;
  std::uint32_t first_unmapped = 0;
  for (std::size_t k = 0; k < n; ++k) {
    float xyzr[4];
    std::memcpy(xyzr, bytes.data() + 16 * k, sizeof xyzr);
    bool kept = false;
    keep_in_range(Eigen::Vector3f(xyzr[0], xyzr[1], xyzr[2]), min_range_, max_range_, f, kept);
    if (!kept || !with_labels) continue;
    std::uint32_t v;
    std::memcpy(&v, labels.data() + 4 * k, sizeof v);
    const std::uint32_t semantic = v & 0xFFFFu;
    int c = static_cast<int>(semantic);
    if (kitti_learning_map_) {
      c = semantic_kitti_train_id(semantic);
      if (c < 0) {
        if (unmapped++ == 0) first_unmapped = semantic;
        c = 0;
      }
    }
    category.push_back(c);
    instance.push_back(static_cast<std::int32_t>(v >> 16));
  }
  if (with_labels) {
    f.segmentation =
        segment_points(category, instance, {}, categories_, label_path(number).string());
    if (unmapped > 0)
      f.segmentation.warnings.push_back(label_path(number).string() + ": " +
                                        std::to_string(unmapped) +
                                        " points with semantic ids outside the SemanticKITTI table "
                                        "(first: " +
                                        std::to_string(first_unmapped) + "), left void");
  }
  return f;
}

PointFrameData PointSequence::load_ply(int number, bool with_labels) const {
  PointFrameData f;
  f.number = number;
  f.pose = read_pose(pose_source(number));
  const fs::path path = scan_path(number);
  const PlyData data = read_ply_data(path);
  const auto *x = data.find("x"), *y = data.find("y"), *z = data.find("z");
  if (!x || !y || !z) throw InputError(path.string(), "PLY has no vertex properties x y z");
  const std::vector<double>* label = with_labels ? data.find("label") : nullptr;
  if (with_labels && !label) throw InputError(path.string(), "PLY has no vertex property 'label'");
  const std::vector<double>* inst = with_labels ? data.find("instance") : nullptr;
  const std::vector<double>* score = with_labels ? data.find("score") : nullptr;
  auto integer = [&](const std::vector<double>& column, std::size_t k, const char* name) {
    const double v = column[k];
    if (!(v == std::floor(v) && std::abs(v) < 2147483648.0)) {
      std::ostringstream shown;
      shown << v;
      throw InputError(path.string(), "vertex " + std::to_string(k) + " has " + name + " " +
                                          shown.str() + ", not a 32-bit integer");
    }
    return static_cast<std::int32_t>(v);
  };
  const std::size_t n = data.vertex_count;
  f.points.reserve(n);
  std::vector<std::int32_t> category, instance;
  std::vector<float> scores;
  for (std::size_t k = 0; k < n; ++k) {
    bool kept = false;
    keep_in_range(Eigen::Vector3f(static_cast<float>((*x)[k]), static_cast<float>((*y)[k]),
                                  static_cast<float>((*z)[k])),
                  min_range_, max_range_, f, kept);
    if (!kept || !label) continue;
    category.push_back(integer(*label, k, "label"));
    instance.push_back(inst ? integer(*inst, k, "instance") : 0);
    if (score) {
      const double s = (*score)[k];
      if (!(s >= 0 && s <= 1))
        throw InputError(path.string(),
                         "vertex " + std::to_string(k) + " has a score outside [0, 1]");
      scores.push_back(static_cast<float>(s));
    }
  }
  if (label)
    f.segmentation = segment_points(category, instance, scores, categories_, path.string());
  return f;
}

}  // namespace pvdb
