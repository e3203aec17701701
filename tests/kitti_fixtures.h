#pragma once
// Hand-made KITTI odometry files for reader tests: calib.txt's projection lines and the bytes of
// velodyne .bin scans and .label files.
#include <array>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace pvdb::testing {

// P0-P3 of a calib.txt (the readers use only Tr; these make the file look like KITTI's).
inline const char* const kKittiProjections =
    "P0: 7.2e+02 0 6.0e+02 0 0 7.2e+02 1.7e+02 0 0 0 1 0\n"
    "P1: 7.2e+02 0 6.0e+02 -3.8e+02 0 7.2e+02 1.7e+02 0 0 0 1 0\n"
    "P2: 7.2e+02 0 6.0e+02 4.4e+01 0 7.2e+02 1.7e+02 2.1e-01 0 0 1 2.7e-03\n"
    "P3: 7.2e+02 0 6.0e+02 -3.3e+02 0 7.2e+02 1.7e+02 2.1e+00 0 0 1 2.7e-03\n";

// A velodyne .bin: float32 x y z reflectance per point.
inline std::string bin_of(const std::vector<std::array<float, 4>>& points) {
  std::string bytes(points.size() * 16, '\0');
  std::memcpy(bytes.data(), points.data(), bytes.size());
  return bytes;
}

// A .label file: one uint32 per point.
inline std::string labels_of(const std::vector<std::uint32_t>& labels) {
  std::string bytes(labels.size() * 4, '\0');
  std::memcpy(bytes.data(), labels.data(), bytes.size());
  return bytes;
}

}  // namespace pvdb::testing
