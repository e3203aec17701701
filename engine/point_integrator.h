#pragma once
// The second sensor front end: ray-based TSDF integration of one posed point set (LiDAR or any
// range sensor). Each point updates the voxels its sensor ray crosses within the band
// [d - truncation, d + truncation] around its range d (with carving, also the voxels of already
// allocated leaves between the sensor and the band), with the signed distance along the ray.
// The work is bucketed by leaf: every band leaf lists the points whose rays cross it in point
// order, and one task per leaf applies them in that order, without locks, so the map is the same
// for any thread count. Labels feed the same tallies (label_tally.h) as the depth front end.
// Internal to the engine (pulls in OpenVDB through grids/map_grids.h).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "engine/integrator.h"
#include "engine/label_tally.h"
#include "engine/mapper.h"
#include "grids/map_grids.h"

namespace pvdb {

struct PointFrame {
  std::vector<Eigen::Vector3d> points;               // world metres, finite, away from the origin
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // sensor origin in world
};

struct PointIntegrationOptions {
  float max_weight = 10000.0f;
  bool carve = false;  // also update allocated leaves between sensor and band (free space)
  float label_band =
      0.0f;  // |sdf| below this marks a voxel "visible near the surface"; 0 = truncation
  PointWeighting weighting = PointWeighting::kConstant;
};

// The band leaves of a frame, sorted, each with the points whose rays cross it (ascending).
struct PointBand {
  std::vector<openvdb::Coord> origins;
  std::vector<std::uint32_t> first;   // origins.size() + 1 offsets into `points`
  std::vector<std::uint32_t> points;  // point indices
};

PointBand point_band(const PointFrame& frame, const MapGrids& grids,
                     const PointIntegrationOptions& options);

// Labels of a point frame: which segment (or -1) each point shows.
struct PointLabelPass : SegmentLabels {
  const std::vector<std::int32_t>* segment_of_point = nullptr;
};

// Pass 1 over `leaves` (touch_leaves of band.origins, same order): TSDF and weight of every voxel
// a band ray crosses with sdf >= -truncation (and <= truncation unless carving); with labels, a
// voxel within the label band takes the segment of the point nearest to the surface there
// (lowest index on ties) and enters the tallies. Parallel over leaves; deterministic.
IntegrationResult integrate_points(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                   const PointBand& band, const PointFrame& frame,
                                   const PointIntegrationOptions& options,
                                   const PointLabelPass* labels);

// The weight of one observation at signed distance `sdf` (metres): 1, or with linear drop-off 1
// down to -epsilon (one voxel) and falling linearly to 0 at -truncation.
float point_weight(PointWeighting weighting, float sdf, float truncation, float epsilon);

}  // namespace pvdb
