#pragma once
// Prediction transfer onto ground-truth vertices: each GT vertex takes the instance and label
// of the nearest labelled point (exact nearest neighbour, nanoflann k-d tree), or none
// (instance 0, label 0) when that point is farther than the maximum distance.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "io/mesh.h"

namespace pvdb::evaluation {

// Per-vertex panoptic labels: instance id (0 = none) and class id (0 = void / unlabelled).
struct PanopticLabels {
  std::vector<std::int32_t> instances;
  std::vector<std::int32_t> labels;
};

// A labelled point set, e.g. the vertices of a reconstructed mesh or the voxels of a map.
struct LabelledPoints {
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::int32_t> instances;  // one per position
  std::vector<std::int32_t> labels;     // one per position
};

// The vertices of a mesh PLY with vertex properties `instance` and `label` (our mesh format).
// Throws InputError naming the file when it cannot be read or lacks either property.
LabelledPoints read_labelled_ply(const std::filesystem::path& path);

struct Transfer {
  PanopticLabels labels;                // one per target
  std::size_t beyond_max_distance = 0;  // targets left unlabelled by the distance limit
};

// Labels every target with its nearest source point within `max_distance` (metres, inclusive);
// ties go to the point the k-d tree meets first (deterministic). An empty source labels nothing.
Transfer transfer_labels(const LabelledPoints& source, const std::vector<Eigen::Vector3f>& targets,
                         float max_distance);

// `mesh` (geometry only) coloured by `labels` for viewing: a fixed colour per instance id,
// dark grey where unlabelled; `instances` and `labels` columns set from `labels`.
Mesh colored_by_labels(const Mesh& mesh, const PanopticLabels& labels);

}  // namespace pvdb::evaluation
