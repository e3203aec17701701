// Marching cubes on exact signed distance fields written straight into the grids.
#include <catch2/catch.hpp>

#include <cmath>
#include <map>
#include <random>

#include <Eigen/Geometry>

#include "grids/marching_cubes_table.h"
#include "grids/mesh_extraction.h"

using namespace pvdb;

namespace {

// Fills every voxel of [-n, n]^3 with f(ijk) (weight 1), marking it observed.
template <typename F>
MapGrids field_map(double voxel_size, int n, F f) {
  MapSettings s;
  s.voxel_size = voxel_size;
  s.truncation = 3 * voxel_size;
  s.with_color = false;
  MapGrids g = MapGrids::create(s);
  auto tsdf = g.tsdf->getAccessor();
  auto weight = g.weight->getAccessor();
  auto inst = g.instance->getAccessor();
  auto iw = g.instance_weight->getAccessor();
  for (int x = -n; x <= n; ++x)
    for (int y = -n; y <= n; ++y)
      for (int z = -n; z <= n; ++z) {
        const openvdb::Coord c(x, y, z);
        tsdf.setValue(c, static_cast<float>(f(x * voxel_size, y * voxel_size, z * voxel_size)));
        weight.setValue(c, 1.0f);
        inst.setValue(c, x < 0 ? 1 : 2);
        iw.setValue(c, 1.0f);
      }
  return g;
}

std::map<std::pair<int, int>, int> edge_uses(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> uses;
  for (const auto& f : mesh.faces)
    for (int e = 0; e < 3; ++e) {
      const int a = f[e], b = f[(e + 1) % 3];
      ++uses[{std::min(a, b), std::max(a, b)}];
    }
  return uses;
}

}  // namespace

TEST_CASE("case table: each case's triangles use exactly its sign-changing edges", "[mc]") {
  const auto& edges = marching_cubes::edges();
  for (int cube = 0; cube < 256; ++cube) {
    std::uint16_t changing = 0, used = 0;
    for (int e = 0; e < 12; ++e) {
      const int a = edges[e].corner, b = a | (1 << edges[e].axis);
      if (((cube >> a) & 1) != ((cube >> b) & 1)) changing |= 1 << e;
    }
    for (const auto& tri : marching_cubes::triangles()[cube])
      for (auto e : tri) used |= 1 << e;
    INFO("case " << cube);
    REQUIRE(used == changing);
    // Complementary cases have the same triangles, reversed (only ambiguous faces differ).
    if (__builtin_popcount(changing) == 3) REQUIRE(marching_cubes::triangles()[cube].size() == 1);
  }
}

TEST_CASE("exact sphere SDF gives a closed, outward, accurate mesh", "[mc]") {
  const double vs = 0.05, r = 0.61;
  const MapGrids g = field_map(vs, 16, [&](double x, double y, double z) {
    return std::sqrt(x * x + y * y + z * z) - r;
  });
  const Mesh mesh = extract_mesh(g);
  REQUIRE(mesh.faces.size() > 1000);
  for (const auto& [edge, uses] : edge_uses(mesh)) REQUIRE(uses == 2);
  double worst = 0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, std::abs(v.cast<double>().norm() - r));
  CHECK(worst < 0.1 * vs);
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f a = mesh.vertices[f[0]], b = mesh.vertices[f[1]], c = mesh.vertices[f[2]];
    REQUIRE((b - a).cross(c - a).dot(a + b + c) > 0);
  }
  // Instance of each vertex: the id of the nearer corner (x < 0 -> 1, else 2).
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const float x = mesh.vertices[i].x() / static_cast<float>(vs);
    if (x < -0.51f) REQUIRE(mesh.instances[i] == 1);
    if (x > 0.51f) REQUIRE(mesh.instances[i] == 2);
  }
}

TEST_CASE("random fields with ambiguous cubes stay closed (no boundary edges)", "[mc]") {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 5; ++trial) {
    std::vector<float> values;
    const int n = 6;
    std::uniform_int_distribution<int> coin(0, 1);
    // Random signs inside, positive on the border: closed surfaces around every negative blob.
    const MapGrids g = field_map(0.1, n, [&](double x, double y, double z) {
      const int i = static_cast<int>(std::lround(x / 0.1)), j = static_cast<int>(std::lround(y / 0.1)),
                k = static_cast<int>(std::lround(z / 0.1));
      if (std::max({std::abs(i), std::abs(j), std::abs(k)}) >= n) return 1.0;
      return coin(rng) ? 0.5 : -0.5;
    });
    const Mesh mesh = extract_mesh(g);
    REQUIRE(!mesh.faces.empty());
    for (const auto& [edge, uses] : edge_uses(mesh)) REQUIRE(uses % 2 == 0);  // closed; an ambiguous face may pair two sheets
  }
}

TEST_CASE("cubes with an unobserved corner are not meshed", "[mc]") {
  const double vs = 0.05;
  MapGrids g = field_map(vs, 10, [](double, double, double z) { return z - 0.012; });
  // Unobserve the half-space x > 0: no vertex may lie beyond x = 0.
  auto weight = g.weight->getAccessor();
  for (int x = 1; x <= 10; ++x)
    for (int y = -10; y <= 10; ++y)
      for (int z = -10; z <= 10; ++z) weight.setValue(openvdb::Coord(x, y, z), 0.0f);
  const Mesh mesh = extract_mesh(g);
  REQUIRE(!mesh.faces.empty());
  for (const auto& v : mesh.vertices) {
    REQUIRE(v.x() <= 1e-6f);
    REQUIRE(std::abs(v.z() - 0.012f) < 1e-5f);
  }
}
