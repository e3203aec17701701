#pragma once
// Camera-to-world poses as 4x4 text matrices (one row per line, ScanNet and 7-Scenes layout).
// A bad pose (non-finite, non-rigid) is reported through Pose::status, never thrown; a missing or
// malformed file is an InputError naming it.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace pvdb {

enum class PoseStatus { kValid, kNonFinite, kNonRigid };

struct Pose {
  Eigen::Matrix4d camera_to_world = Eigen::Matrix4d::Identity();
  PoseStatus status = PoseStatus::kValid;
};

// The matrix with its status: non-finite, non-rigid (rotation off by > 1e-3, last row not
// 0 0 0 1) or valid.
Pose pose_from_matrix(const Eigen::Matrix4d& camera_to_world);

// Reads 16 numbers (inf/nan accepted and reported through status, as ScanNet marks lost
// tracking with -inf). Throws InputError naming the file when it is missing or not 16 numbers.
Pose read_pose(const std::string& path);

// Whitespace-separated numbers of `text` (strtod: "nan" and "-inf" parse); nullopt at the first
// token that is not a number, whose first 32 characters go to `bad`.
std::optional<std::vector<double>> numbers_in(const std::string& text, std::string& bad);

// Parses whitespace separated numbers of a text file; strtod semantics, so "-inf" and "nan" parse.
// Throws InputError naming the file when it is missing or holds a token that is not a number.
std::vector<double> read_numbers(const std::string& path);

const char* to_string(PoseStatus status);

}  // namespace pvdb
