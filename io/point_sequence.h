#pragma once
// Posed point-cloud sequences on disk (LiDAR or any range sensor). Two layouts, detected from the
// files present:
//  - KITTI odometry / SemanticKITTI: velodyne/NNNNNN.bin (float32 x y z reflectance), calib.txt
//    (`Tr:` or `Tr_velo_to_cam:`, 3x4 velodyne-to-camera-0), poses.txt (one 3x4 camera-0 pose per
//    line, line n for scan n; `poses_file` overrides it), optional labels/NNNNNN.label (uint32:
//    low 16 bits semantic id, high 16 bits instance id). The sensor-to-world pose of scan n is
//    Tr^-1 * pose_n * Tr (world = the velodyne frame of the first pose). Semantic ids go through
//    the SemanticKITTI learning map onto its 19 train classes, unless a categories JSON is given:
//    then they are that set's category ids as they are.
//  - Point clouds: points/N.ply (ascii or binary; vertex x y z in the sensor frame, optional
//    `label` = category id, `instance` = per-scan instance id, `score`), pose/N.txt (4x4
//    sensor-to-world), optional panoptic_categories.json (else the SemanticKITTI train classes).
// Points that are not finite or lie outside [min_range, max_range] of the sensor are dropped and
// counted. Labelled points form segments: a thing category with a non-zero instance id is one
// segment per (category, instance); a stuff category one segment per category; category 0,
// unknown categories and things without an instance id are void.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "io/categories.h"
#include "io/pose.h"
#include "io/segmentation.h"

namespace pvdb {

enum class PointLayout { kKitti, kPointCloud };

const char* to_string(PointLayout layout);  // "kitti", "points"

struct PointSequenceOptions {
  std::string poses_file;  // KITTI: poses instead of SEQUENCE/poses.txt
  std::string categories;  // COCO-style categories JSON overriding the layout's own
  double min_range = -1;   // metres from the sensor; negative: the layout's default
  double max_range = -1;   // (KITTI 2 and 70 m, point clouds 0 and unlimited)
};

struct PointFrameData {
  int number = 0;
  std::vector<Eigen::Vector3f> points;  // sensor frame, finite, within range
  Pose pose;                            // sensor-to-world
  PointSegmentation segmentation;       // one entry per kept point when labels were loaded
  std::size_t non_finite = 0;           // points dropped for a non-finite coordinate
  std::size_t out_of_range = 0;         // points dropped by the range filter
};

// Groups per-point category and instance ids into segments (rules above); `score` (empty = 1)
// gives each segment the mean of its points' scores. `where` prefixes the warnings.
PointSegmentation segment_points(const std::vector<std::int32_t>& category,
                                 const std::vector<std::int32_t>& instance,
                                 const std::vector<float>& score, const CategorySet& categories,
                                 const std::string& where);

class PointSequence {
 public:
  // True when `dir` looks like a point-cloud layout (velodyne/ or points/ + pose/).
  static bool detect(const std::filesystem::path& dir);
  // Opens `dir`, detects its layout, lists scan numbers (sorted; gaps allowed), reads calibration
  // and poses (KITTI) and the category set. Throws InputError naming the file for a missing
  // directory, unknown layout, no scans, a missing or malformed calib.txt / poses.txt / categories
  // file, or fewer poses than scans.
  static PointSequence open(const std::filesystem::path& dir,
                            const PointSequenceOptions& options = {});

  PointLayout layout() const { return layout_; }
  const std::filesystem::path& root() const { return root_; }
  std::size_t size() const { return numbers_.size(); }
  int frame_number(std::size_t i) const { return numbers_.at(i); }
  double min_range() const { return min_range_; }
  double max_range() const { return max_range_; }
  const CategorySet& categories() const { return categories_; }
  // KITTI: labels/ exists; point clouds: the first scan has a `label` property.
  bool has_labels() const { return has_labels_; }
  const Eigen::Matrix4d& velodyne_to_camera() const { return tr_; }  // KITTI's Tr (else identity)

  std::filesystem::path scan_path(int number) const;
  std::filesystem::path label_path(int number) const;  // KITTI only
  // Where scan `number`'s pose comes from, for messages: its file, or "FILE line N".
  std::string pose_source(int number) const;

  // Reads scan i (and its labels when `with_labels`); safe to call for several scans at once.
  // Throws InputError naming the file for a missing or malformed scan (a .bin whose size is not
  // a multiple of 16 bytes), a label file whose count differs from the scan's points, or a
  // malformed pose file; non-finite poses are reported in PointFrameData::pose.status.
  PointFrameData load(std::size_t i, bool with_labels) const;

 private:
  PointLayout layout_ = PointLayout::kKitti;
  std::filesystem::path root_;
  std::vector<int> numbers_;
  double min_range_ = 0, max_range_ = 0;  // max 0 = unlimited
  CategorySet categories_;
  bool kitti_learning_map_ = false;  // KITTI semantic ids go through the SemanticKITTI map
  bool has_labels_ = false;
  Eigen::Matrix4d tr_ = Eigen::Matrix4d::Identity();
  std::filesystem::path poses_file_;
  std::vector<Pose> poses_;      // KITTI: sensor-to-world per line
  std::vector<int> pose_lines_;  // KITTI: the file line of each pose
  PointFrameData load_kitti(int number, bool with_labels) const;
  PointFrameData load_ply(int number, bool with_labels) const;
};

}  // namespace pvdb
