#pragma once
// Trajectory and frame-list files of the TUM RGB-D, Replica (NICE-SLAM packaging) and Redwood /
// Open3D layouts. Every reader throws InputError naming the file and line for malformed content;
// non-finite or non-rigid poses are reported through Pose::status, not thrown.
#include <filesystem>
#include <string>
#include <vector>

#include "io/pose.h"

namespace pvdb {

// A pose and the 1-based line of the file it was read from.
struct TrajectoryPose {
  Pose pose;
  int line = 0;
  double timestamp = 0;  // TUM only
};

// TUM groundtruth.txt: "timestamp tx ty tz qx qy qz qw" per line, '#' comments; sorted by time.
std::vector<TrajectoryPose> read_tum_trajectory(const std::filesystem::path& path);

// TUM rgb.txt / depth.txt: "timestamp relative/path" per line, '#' comments; sorted by time.
struct TimedFile {
  double timestamp = 0;
  std::filesystem::path file;  // relative to the list's directory, made absolute
};
std::vector<TimedFile> read_tum_file_list(const std::filesystem::path& path);

// Replica traj.txt (NICE-SLAM): one camera-to-world 4x4, row-major, 16 numbers per line.
std::vector<TrajectoryPose> read_matrix_per_line(const std::filesystem::path& path);

// Open3D / Redwood .log: per frame a line of three integers, then the 4x4 in four lines.
std::vector<TrajectoryPose> read_log_trajectory(const std::filesystem::path& path);

}  // namespace pvdb
