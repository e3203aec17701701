#pragma once
// PLY meshes. Writing: binary little endian, vertex `x y z` float, `red green blue` uchar,
// `instance` int, `label` int, then `vertex_indices` faces (DESIGN.md), atomically.
// Reading: `ascii`, `binary_little_endian` or `binary_big_endian`, any elements and properties;
// vertex scalar properties are kept by name, the face list `vertex_indices` (or `vertex_index`)
// is fan-triangulated, everything else is skipped by its declared type.
#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "io/mesh.h"

namespace pvdb {

// Writes `mesh` to `path` atomically; missing colour/instance/label columns are written as 0.
void write_ply(const std::filesystem::path& path, const Mesh& mesh);

// The vertex columns and triangles of a PLY file.
struct PlyData {
  std::size_t vertex_count = 0;
  std::vector<std::string> vertex_property_names;  // scalar vertex properties, in file order
  // name -> one value per vertex (exact for every PLY type: all fit a double)
  std::map<std::string, std::vector<double>> vertex_properties;
  std::vector<std::array<std::int32_t, 3>> triangles;

  // The column of vertex property `name`, or nullptr when the file has none.
  const std::vector<double>* find(const std::string& name) const;
};

// Reads every vertex property and the faces of `path`. Throws InputError naming the file for a
// missing file, a malformed header, truncated or non-numeric data, or a face index out of range.
PlyData read_ply_data(const std::filesystem::path& path);

// Reads `path` as a Mesh: positions from `x y z` (required), colours when `red green blue` are
// all present, instances from `instance` and labels from `label` when present, triangles.
// Same errors as read_ply_data, plus a missing `x y z`.
Mesh read_ply(const std::filesystem::path& path);

}  // namespace pvdb
