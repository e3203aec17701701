#include "io/pose.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <vector>

#include <Eigen/Dense>

#include "io/camera.h"
#include "io/error.h"

namespace pvdb {

std::optional<std::vector<double>> numbers_in(const std::string& text, std::string& bad) {
  std::istringstream words(text);
  std::vector<double> values;
  std::string token;
  while (words >> token) {
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') {
      bad = token.substr(0, 32);
      return std::nullopt;
    }
    values.push_back(v);
  }
  return values;
}

std::vector<double> read_numbers(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open file");
  std::ostringstream text;
  text << in.rdbuf();
  std::string bad;
  std::optional<std::vector<double>> values = numbers_in(text.str(), bad);
  if (!values) throw InputError(path, "not a number: '" + bad + "'");
  return *values;
}

Pose pose_from_matrix(const Eigen::Matrix4d& camera_to_world) {
  Pose pose;
  pose.camera_to_world = camera_to_world;
  if (!camera_to_world.allFinite()) {
    pose.status = PoseStatus::kNonFinite;
    return pose;
  }
  const Eigen::Matrix3d R = camera_to_world.topLeftCorner<3, 3>();
  const double orthogonality = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const Eigen::RowVector4d last = camera_to_world.row(3);
  if (orthogonality > 1e-3 || std::abs(R.determinant() - 1.0) > 1e-3 ||
      (last - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6) {
    pose.status = PoseStatus::kNonRigid;
  }
  return pose;
}

Pose read_pose(const std::string& path) {
  const std::vector<double> v = read_numbers(path);
  if (v.size() != 16) {
    throw InputError(path, "expected a 4x4 pose (16 numbers), found " + std::to_string(v.size()));
  }
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[r * 4 + c];
  return pose_from_matrix(m);
}

const char* to_string(PoseStatus status) {
  switch (status) {
    case PoseStatus::kValid: return "valid";
    case PoseStatus::kNonFinite: return "non-finite pose";
    case PoseStatus::kNonRigid: return "non-rigid pose";
  }
  return "?";
}

Intrinsics read_intrinsics_matrix(const std::string& path) {
  const std::vector<double> v = read_numbers(path);
  Intrinsics k;
  if (v.size() == 9) {
    k.fx = v[0]; k.cx = v[2]; k.fy = v[4]; k.cy = v[5];
  } else if (v.size() == 16) {
    k.fx = v[0]; k.cx = v[2]; k.fy = v[5]; k.cy = v[6];
  } else {
    throw InputError(path, "expected a 3x3 or 4x4 intrinsics matrix, found " +
                               std::to_string(v.size()) + " numbers");
  }
  if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.cx) || !std::isfinite(k.cy)) {
    throw InputError(path, "intrinsics need positive finite focal lengths");
  }
  return k;
}

Intrinsics Intrinsics::scaled(double s) const {
  Intrinsics k = *this;
  k.width = static_cast<int>(std::lround(width * s));
  k.height = static_cast<int>(std::lround(height * s));
  const double sx = static_cast<double>(k.width) / width;
  const double sy = static_cast<double>(k.height) / height;
  // Pixel centres at integers: a pixel edge at -0.5 maps to -0.5.
  k.fx = fx * sx;
  k.fy = fy * sy;
  k.cx = (cx + 0.5) * sx - 0.5;
  k.cy = (cy + 0.5) * sy - 0.5;
  return k;
}

}  // namespace pvdb
