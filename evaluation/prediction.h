#pragma once
// A reconstruction as the labelled points evaluation transfers onto GT vertices: a map's
// surface (mesh vertices labelled by voxel instance and instance class) or a mesh PLY.
#include <filesystem>

#include "engine/mapper.h"
#include "evaluation/transfer.h"

namespace pvdb::evaluation {

// The mesh vertices of `map` with their instance ids and instance classes.
LabelledPoints labelled_surface(const Mapper& map);

// A .vdb map (its surface, as labelled_surface) or a .ply mesh with vertex properties instance
// and label. Throws InputError naming the file for another extension or an unreadable file, and
// MissingInputError when it does not exist.
LabelledPoints read_prediction(const std::filesystem::path& path);

}  // namespace pvdb::evaluation
