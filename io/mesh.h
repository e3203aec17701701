#pragma once
// A triangle mesh with the per-vertex attributes PanopticVDB exports (DESIGN.md: colour,
// instance id with 0 = none, category label with 0 = void). A plain value; every attribute vector
// is either empty or one entry per vertex, and faces index into `vertices`.
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace pvdb {

struct Mesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<std::uint8_t, 3>> colors;  // empty or one per vertex
  std::vector<std::int32_t> instances;              // empty or one per vertex
  std::vector<std::int32_t> labels;                 // empty or one per vertex
  std::vector<std::array<std::int32_t, 3>> faces;
};

}  // namespace pvdb
