#pragma once
// Posed RGB-D sequences on disk. Five layouts, detected from the files present:
//  - ScanNet export: color/N.jpg, depth/N.png, pose/N.txt, intrinsic/intrinsic_{depth,color}.txt
//  - 7-Scenes / 3DMatch: frame-%06d.{color.jpg,depth.png,pose.txt}, camera-intrinsics.txt
//  - TUM RGB-D: rgb.txt, depth.txt, groundtruth.txt (timestamps, quaternions), depth / 5000 m;
//    each depth frame takes the nearest colour image and pose within max_time_diff
//  - Replica as packaged for NICE-SLAM: results/frameNNNNNN.jpg + depthNNNNNN.png, traj.txt,
//    depth / 6553.5 m, cam_params.json beside or above (else Replica's 1200x680 camera)
//  - Redwood / Open3D: color/ (or image/) and depth/ sorted by name, one .log trajectory,
//    camera_intrinsic.json (Open3D's PinholeCameraIntrinsic), depth in mm
// Frames are numbered by their file names (ScanNet, 7-Scenes, Replica) or 0..N-1 in order.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "io/camera.h"
#include "io/pose.h"
#include "io/trajectory.h"

namespace pvdb {

enum class SequenceLayout { kScanNet, kSevenScenes, kTum, kReplica, kRedwood };

// "scannet", "7scenes", "tum", "replica", "redwood".
const char* to_string(SequenceLayout layout);

// Layout settings from the command line.
struct SequenceOptions {
  std::string tum_camera;       // fr1 | fr2 | fr3 | a 3x3 intrinsics file; empty: from the name
  double max_time_diff = 0.02;  // TUM: seconds from a depth frame to its colour image and pose
};

struct FrameData {
  int number = 0;     // the frame number in the file names
  cv::Mat depth;      // CV_32F metres, 0 = invalid, on the depth camera's grid
  cv::Mat color;      // CV_8UC3 RGB resampled onto the depth grid; empty when not loaded
  Pose pose;          // camera-to-world
};

class Sequence {
 public:
  // Opens `dir`, detects its layout, lists frame numbers (sorted; gaps allowed) and reads the
  // intrinsics. Throws InputError for a missing directory, unknown layout or missing intrinsics.
  static Sequence open(const std::filesystem::path& dir, const SequenceOptions& options = {});

  SequenceLayout layout() const { return layout_; }
  const std::filesystem::path& root() const { return root_; }
  std::size_t size() const { return numbers_.size(); }
  int frame_number(std::size_t i) const { return numbers_.at(i); }
  // Depth intrinsics with the depth image size (from the first readable depth header).
  const Intrinsics& depth_intrinsics() const { return depth_k_; }
  // Colour intrinsics with the first colour image's size (0 x 0 when the sequence has no colour).
  const Intrinsics& color_intrinsics() const { return color_k_; }
  // False for a depth-only sequence: ScanNet layout without color/, 7-Scenes without *.color.*.
  bool has_color() const { return has_color_; }

  std::filesystem::path depth_path(int number) const;
  std::filesystem::path color_path(int number) const;
  std::filesystem::path pose_path(int number) const;  // the trajectory file where there is one
  // Where frame `number`'s pose comes from, for messages: its file, or "FILE line N".
  std::string pose_source(int number) const;
  // TUM: depth frames left out for want of a colour image or a pose within max_time_diff.
  std::size_t unmatched_frames() const { return unmatched_frames_; }

  // Reads frame i; safe to call for several frames at once. Throws InputError naming the file
  // for missing/corrupt images, an image of a different size than the sequence's, or a malformed
  // pose; non-finite poses are reported in FrameData::pose.status, not thrown.
  FrameData load(std::size_t i, bool with_color) const;

 private:
  SequenceLayout layout_ = SequenceLayout::kScanNet;
  std::filesystem::path root_;
  std::vector<int> numbers_;
  Intrinsics depth_k_, color_k_;
  bool has_color_ = true;
  double depth_units_per_metre_ = 1000;
  // Layouts without per-frame names or pose files: frame i's files and pose.
  std::vector<std::filesystem::path> depth_files_, color_files_;
  std::filesystem::path trajectory_file_;
  std::vector<TrajectoryPose> trajectory_;
  std::size_t unmatched_frames_ = 0;
  cv::Mat color_map_x_, color_map_y_;  // depth pixel -> colour pixel; empty for one camera
  bool same_camera() const;
  void open_tum(const SequenceOptions& options);
  void open_replica();
  void open_redwood();
};

}  // namespace pvdb
