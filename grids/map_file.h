#pragma once
// .vdb map files: plain OpenVDB files holding the grids tsdf, weight, instance, instance_weight
// (+ color) with file metadata: voxel_size, truncation, format_version, and two JSON strings
// (options used, instance table) owned by the caller. Saving is atomic (the old file or the new
// one, never a mix); loading checks the file's bytes first (grids/vdb_guard.h), so a corrupt or
// foreign file is one InputError naming it, never a crash or a huge allocation.
#include <filesystem>
#include <string>

#include "grids/map_grids.h"

namespace pvdb {

constexpr int kMapFormatVersion = 1;

struct MapFile {
  MapGrids grids;
  std::string options_json = "{}";
  std::string instances_json = "{}";
};

// Writes atomically (temporary file, then rename); the same map gives the same bytes (the header's
// UUID is a hash of the content, not random). Throws InputError naming the path on failure.
void save_map(const std::filesystem::path& path, const MapFile& map);

// Reads a map; throws InputError naming the file when it is missing, not a .vdb, lacks one of the
// required grids or metadata, or was written by a newer format version.
MapFile load_map(const std::filesystem::path& path);

}  // namespace pvdb
