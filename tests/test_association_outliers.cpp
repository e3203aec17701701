// Outlier rejection of detection voxels: DBSCAN on the voxel lattice and a Gaussian interval.
#include <catch2/catch.hpp>

#include "association/outliers.h"

using namespace pvdb::association;

TEST_CASE("chi-square quantiles of 3 degrees of freedom", "[outliers]") {
  CHECK(chi_square_3_quantile(0.95) == Approx(7.8147).epsilon(1e-4));
  CHECK(chi_square_3_quantile(0.99) == Approx(11.3449).epsilon(1e-4));
  CHECK(chi_square_3_quantile(0.5) == Approx(2.3660).epsilon(1e-4));
  CHECK_THROWS(chi_square_3_quantile(1.0));
}

TEST_CASE("DBSCAN keeps the big cluster and drops stray voxels and small clusters", "[outliers]") {
  std::vector<VoxelCoord> v;
  for (int x = 0; x < 5; ++x)
    for (int y = 0; y < 5; ++y) v.push_back({x, y, 0});  // 25-voxel plate
  v.push_back({20, 0, 0});                               // a lone voxel
  for (int x = 0; x < 3; ++x) v.push_back({40 + x, 0, 0});  // a 3-voxel line
  // Border point: touches one plate voxel only.
  v.push_back({5, 5, 1});
  const auto keep = dbscan_keep(v, 3, 10);
  for (int i = 0; i < 25; ++i) CHECK(keep[i] == 1);
  CHECK(keep[25] == 0);
  CHECK(keep[26] == 0);
  CHECK(keep[27] == 0);
  CHECK(keep[28] == 0);
  CHECK(keep[29] == 1);  // joins the plate's cluster as a border point
  // A minimum cluster size of 3 keeps the line too: its middle voxel has 2 neighbours, so with
  // min_neighbours 2 it is a core point and both ends join it.
  const auto keep_small = dbscan_keep(v, 2, 3);
  CHECK(keep_small[26] == 1);
  CHECK(keep_small[27] == 1);
  CHECK(keep_small[28] == 1);
  CHECK(keep_small[25] == 0);
}

TEST_CASE("Gaussian interval drops far voxels and keeps a compact set", "[outliers]") {
  std::vector<VoxelCoord> v;
  for (int x = -3; x <= 3; ++x)
    for (int y = -3; y <= 3; ++y)
      for (int z = -3; z <= 3; ++z) v.push_back({x, y, z});
  v.push_back({30, 0, 0});
  const auto keep = gaussian_keep(v, 0.95);
  CHECK(keep.back() == 0);
  // Of the 343 cube voxels only the corners are far out: the variance per axis is ~4 + 2.6
  // (the outlier) so the cube's corners (d^2 ~ 27/6.6 ~ 4) stay within 7.81.
  int kept = 0;
  for (std::size_t i = 0; i + 1 < v.size(); ++i) kept += keep[i];
  CHECK(kept == 343);
  CHECK(gaussian_keep({{0, 0, 0}, {5, 5, 5}}, 0.95) == std::vector<char>{1, 1});
}
