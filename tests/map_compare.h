#pragma once
// Voxel-by-voxel equality of two maps' grids, for determinism, round-trip and resume tests.
#include <catch2/catch.hpp>
#include <string>
#include <type_traits>

#include "grids/map_file.h"

namespace pvdb::testing {

// Requires `b` to equal `a`: same leaves, background and active voxels, each with the same
// value. Returns the number of active voxels compared.
template <typename GridPtr>
std::size_t require_same_grid(const GridPtr& a, const GridPtr& b, const std::string& name) {
  INFO("grid " << name);
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE(a->activeVoxelCount() == b->activeVoxelCount());
  REQUIRE(a->tree().leafCount() == b->tree().leafCount());
  CHECK(a->background() == b->background());
  auto acc = b->getConstAccessor();
  std::size_t compared = 0, differing = 0;
  for (auto it = a->cbeginValueOn(); it; ++it, ++compared) {
    typename std::decay_t<decltype(*a)>::ValueType v;
    if (!acc.probeValue(it.getCoord(), v) || !(v == *it)) ++differing;
  }
  REQUIRE(differing == 0);
  return compared;
}

// Every grid of two maps equal (colour too when either has it).
inline void require_same_grids(const MapGrids& a, const MapGrids& b) {
  require_same_grid(a.tsdf, b.tsdf, "tsdf");
  require_same_grid(a.weight, b.weight, "weight");
  require_same_grid(a.instance, b.instance, "instance");
  require_same_grid(a.instance_weight, b.instance_weight, "instance_weight");
  REQUIRE(static_cast<bool>(a.color) == static_cast<bool>(b.color));
  if (a.color) require_same_grid(a.color, b.color, "color");
}

}  // namespace pvdb::testing
