#pragma once
// The second sensor front end: ray-based TSDF integration of one posed point set (LiDAR or any
// range sensor). Each point updates the voxels its sensor ray crosses within the band
// [d - truncation, d + truncation] around its range d (with carving, also the voxels of already
// allocated leaves between the sensor and the band), with the signed distance along the ray; a
// voxel takes one update per frame, the weighted mean of its points' observations.
// The work is bucketed by leaf: every band leaf lists the points whose rays cross it in point
// order (a stable radix sort of (leaf, point) pairs), and one task per leaf applies them in that
// order, without locks, so the map is the same for any thread count. Labels feed the same tallies
// (label_tally.h) as the depth front end. Internal to the engine (pulls in OpenVDB through
// grids/map_grids.h).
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
  std::vector<float> weights;  // each point's observation weight (a count); empty = 1 each
};

// Scratch of merge_points: reused from frame to frame.
struct PointMergeScratch {
  std::vector<std::uint64_t> keys, sorted;
  std::vector<std::uint32_t> histograms;
  std::vector<std::size_t> offsets;  // of each chunk's merged points
  std::vector<Eigen::Vector3d> points;
  std::vector<float> weights;
  std::vector<std::int32_t> segments;
};

// Voxblox's merged integration: the points of `frame` (weights empty) that fall into one voxel
// and, when `segments` is given (one per point), show one segment become one point, their mean,
// of weight their count. The merged points come out in voxel order, each group's segment
// alongside in `segments`. The same result for any thread count. Leaves a frame whose voxel keys
// do not fit 64 bits (beyond 10^5 km at 10 cm) as it is.
void merge_points(PointFrame& frame, std::vector<std::int32_t>* segments, double voxel_size,
                  PointMergeScratch& scratch);

struct PointIntegrationOptions {
  float max_weight = 10000.0f;
  bool carve = false;  // also update allocated leaves between sensor and band (free space)
  float label_band =
      0.0f;  // |sdf| below this marks a voxel "visible near the surface"; 0 = truncation
  PointWeighting weighting = PointWeighting::kConstant;
};

// A point's ray in voxel-index space: unit direction, its componentwise inverse (infinite along
// an axis the ray does not move on), the range from the sensor origin and the point's weight.
struct PointRay {
  double dir[3], inv[3], range;
  float weight;
};

// The band leaves of a frame, sorted, each with the points whose rays cross it (ascending), and
// every point's ray. Reused from frame to frame: its vectors keep their memory.
struct PointBand {
  std::vector<openvdb::Coord> origins;
  std::vector<std::uint32_t> first;   // origins.size() + 1 offsets into `points`
  std::vector<std::uint32_t> points;  // point indices
  std::vector<PointRay> rays;         // one per point of the frame
  // Scratch of the bucketing: (leaf, point) pairs per chunk of points, and radix-sort buffers.
  std::vector<std::vector<std::uint64_t>> chunk_pairs;
  std::vector<std::uint64_t> pairs, sorted;
  std::vector<std::uint32_t> histograms;
};

// Fills `band` (its earlier contents replaced) for `frame`: the leaves each point's band segment
// [range - truncation, range + truncation] crosses and, with carving, the leaves that already
// exist between the sensor and the band. Throws std::invalid_argument if the frame spans more
// leaves than the pair keys can hold (over 10^5 km at 10 cm voxels).
void point_band(const PointFrame& frame, const MapGrids& grids,
                const PointIntegrationOptions& options, PointBand& band);

// Labels of a point frame: which segment (or -1) each point shows.
struct PointLabelPass : SegmentLabels {
  const std::vector<std::int32_t>* segment_of_point = nullptr;
};

// Pass 1 over `leaves` (touch_leaves of band.origins, same order): TSDF and weight of every voxel
// a band ray crosses with sdf >= -truncation (and <= truncation unless carving), updated once with
// the weighted mean of the frame's observations (summed in point order; an observation weighs
// point_weight times the point's weight); with labels, a
// voxel within the label band takes the segment of the point nearest to the surface there
// (lowest index on ties) and enters the tallies. Parallel over leaves; deterministic.
// `recycled` lends its memory to the result's voxel_segment (pass the last frame's, moved).
IntegrationResult integrate_points(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                   const PointBand& band, const PointFrame& frame,
                                   const PointIntegrationOptions& options,
                                   const PointLabelPass* labels, SegmentBuffer recycled = {});

// The weight of one observation at signed distance `sdf` (metres): 1, or with linear drop-off 1
// down to -epsilon (one voxel) and falling linearly to 0 at -truncation.
float point_weight(PointWeighting weighting, float sdf, float truncation, float epsilon);

}  // namespace pvdb
