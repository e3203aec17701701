#include "io/trajectory.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <Eigen/Geometry>

#include "io/error.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {

// The non-empty, non-comment lines of a text file with their 1-based numbers.
std::vector<std::pair<int, std::string>> content_lines(const fs::path& path) {
  std::ifstream in(path);
  if (!in) {
    if (!fs::exists(path)) throw MissingInputError(path.string(), "file is missing");
    throw InputError(path.string(), "cannot open file");
  }
  std::vector<std::pair<int, std::string>> lines;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    lines.emplace_back(number, line);
  }
  return lines;
}

// Whitespace-separated numbers of one line (strtod: "nan", "-inf" parse).
std::vector<double> numbers_of(const fs::path& path, int line_number, const std::string& line) {
  std::string bad;
  std::optional<std::vector<double>> values = numbers_in(line, bad);
  if (!values)
    throw InputError(path.string(),
                     "line " + std::to_string(line_number) + ": not a number: '" + bad + "'");
  return *values;
}

InputError wrong_count(const fs::path& path, int line, std::size_t expected, std::size_t found,
                       const std::string& what) {
  return InputError(path.string(), "line " + std::to_string(line) + ": expected " +
                                       std::to_string(expected) + " numbers (" + what +
                                       "), found " + std::to_string(found));
}

Eigen::Matrix4d row_major(const std::vector<double>& v) {
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[r * 4 + c];
  return m;
}

}  // namespace

std::vector<TrajectoryPose> read_tum_trajectory(const fs::path& path) {
  std::vector<TrajectoryPose> poses;
  for (const auto& [line, text] : content_lines(path)) {
    const std::vector<double> v = numbers_of(path, line, text);
    if (v.size() != 8) throw wrong_count(path, line, 8, v.size(), "timestamp tx ty tz qx qy qz qw");
    if (!std::isfinite(v[0]))
      throw InputError(path.string(), "line " + std::to_string(line) + ": timestamp is not finite");
    // Eigen's rotation of a quaternion that is not unit is not a rotation: pose_from_matrix then
    // reports it non-rigid.
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = q.toRotationMatrix();
    m.topRightCorner<3, 1>() = Eigen::Vector3d(v[1], v[2], v[3]);
    poses.push_back({pose_from_matrix(m), line, v[0]});
  }
  std::stable_sort(poses.begin(), poses.end(),
                   [](const auto& a, const auto& b) { return a.timestamp < b.timestamp; });
  return poses;
}

std::vector<TimedFile> read_tum_file_list(const fs::path& path) {
  std::vector<TimedFile> files;
  for (const auto& [line, text] : content_lines(path)) {
    std::istringstream fields(text);
    std::string stamp, file, extra;
    fields >> stamp >> file;
    char* end = nullptr;
    const double t = std::strtod(stamp.c_str(), &end);
    if (file.empty() || (fields >> extra) || end == stamp.c_str() || *end != '\0' ||
        !std::isfinite(t))
      throw InputError(path.string(),
                       "line " + std::to_string(line) + ": expected 'timestamp filename'");
    files.push_back({t, path.parent_path() / file});
  }
  std::stable_sort(files.begin(), files.end(),
                   [](const auto& a, const auto& b) { return a.timestamp < b.timestamp; });
  return files;
}

std::vector<TrajectoryPose> read_matrix_per_line(const fs::path& path) {
  std::vector<TrajectoryPose> poses;
  for (const auto& [line, text] : content_lines(path)) {
    const std::vector<double> v = numbers_of(path, line, text);
    if (v.size() != 16) throw wrong_count(path, line, 16, v.size(), "a row-major 4x4");
    poses.push_back({pose_from_matrix(row_major(v)), line, 0});
  }
  return poses;
}

std::vector<TrajectoryPose> read_log_trajectory(const fs::path& path) {
  const auto lines = content_lines(path);
  std::vector<TrajectoryPose> poses;
  for (std::size_t i = 0; i < lines.size(); i += 5) {
    const int header = lines[i].first;
    const std::size_t metadata = numbers_of(path, header, lines[i].second).size();
    if (metadata != 3) throw wrong_count(path, header, 3, metadata, "the frame's metadata line");
    if (i + 4 >= lines.size())
      throw InputError(path.string(), "line " + std::to_string(header) +
                                          ": the trajectory ends inside this frame's 4x4");
    std::vector<double> m;
    for (std::size_t r = 1; r <= 4; ++r) {
      const std::vector<double> row = numbers_of(path, lines[i + r].first, lines[i + r].second);
      if (row.size() != 4) throw wrong_count(path, lines[i + r].first, 4, row.size(), "a 4x4 row");
      m.insert(m.end(), row.begin(), row.end());
    }
    poses.push_back({pose_from_matrix(row_major(m)), header, 0});
  }
  return poses;
}

}  // namespace pvdb
