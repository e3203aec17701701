#pragma once
// ScanNet 3D panoptic ground truth of one scene, from SCENE_vh_clean_2.ply,
// SCENE_vh_clean_2.0.010000.segs.json (`segIndices`: a segment id per vertex),
// SCENE.aggregation.json (`segGroups`: `objectId`, raw `label` name, `segments`) and a label table.
// Per vertex: class = the nyu40 id of the segGroup's label when it is one of
// CategorySet::scannet20(), else 0 (void); instance = objectId + 1 for things, one id per stuff
// class (numbered after the things': max objectId + 2, + 3, ... in CategorySet order), 0 for
// void. Later segGroups overwrite earlier ones, as in ScanNet's export script.
#include <filesystem>
#include <string>

#include "io/label_table.h"
#include "io/mesh.h"

namespace pvdb {

struct ScanNetScene {
  std::string name;
  // vertices, colours and faces of the vh_clean_2 mesh; `labels` = GT class, `instances` = GT
  // instance, one per vertex
  Mesh mesh;
};

// The folder holding a scene's files: dir/scene when that is a directory, else dir itself.
std::filesystem::path scannet_scene_dir(const std::filesystem::path& dir, const std::string& scene);

// Reads the scene's ground truth. Throws InputError naming the file when one is missing or
// malformed: bad JSON or fields, segIndices not one per vertex, a segGroup segment that no
// vertex has, a negative objectId.
ScanNetScene read_scannet_gt(const std::filesystem::path& dir, const std::string& scene,
                             const LabelTable& table);

}  // namespace pvdb
