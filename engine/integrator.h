#pragma once
// Projective TSDF integration of one posed depth frame over the leaves its truncation band
// touches, and the per-voxel instance vote that follows association. Both passes run in parallel
// over leaves and give the same grids and counts for any thread count. Internal to the engine
// (pulls in OpenVDB through grids/map_grids.h).
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

#include "association/contingency.h"
#include "engine/label_tally.h"
#include "grids/map_grids.h"
#include "io/camera.h"

namespace pvdb {

struct DepthFrame {
  cv::Mat depth;  // CV_32F metres, 0 = invalid, on the integration grid of `k`
  cv::Mat color;  // CV_8UC3 RGB on the same grid, or empty
  Intrinsics k;
  Eigen::Matrix4d camera_to_world = Eigen::Matrix4d::Identity();
};

struct IntegrationOptions {
  float max_weight = 10000.0f;
  bool carve = false;      // also update allocated leaves in front of the band (free space)
  int carve_stride = 4;    // pixel stride of the carving rays
  float label_band = 0.0f; // |sdf| below this marks a voxel "visible near the surface"; 0 = truncation
};

// The leaves holding a voxel that the band [depth - truncation, depth + truncation] of some pixel
// reaches (voxel centre projected onto the pixel, depth along the camera axis), sorted by origin;
// with carving also the allocated leaves between camera and band. Conservative: never misses such
// a leaf, and finds few others: leaves within rounding margins of the band, and leaves the map
// already holds whose marked boxes turn out to hold no band voxel (cheaper for pass 1 to test than
// for the band to rule out; a leaf it would have to allocate is confirmed voxel by voxel).
struct BandLeaves {
  std::vector<openvdb::Coord> origins;
  // Per leaf, its boxes of 2 x 2 x 2 voxels that may hold a band voxel: bit (bx << 4) | (by << 2)
  // | bz for the box of voxels (2bx .. 2bx + 1, 2by .., 2bz ..), local to the leaf. All bits for
  // leaves found only by carving.
  std::vector<std::uint64_t> boxes;
};
// Buffers find_band keeps from one frame to the next (its depth pyramid's levels), instead of
// allocating them afresh, page faults included, every frame. One per caller: two calls must not
// use one scratch at the same time.
class BandScratch {
 public:
  BandScratch();
  ~BandScratch();
  BandScratch(BandScratch&&) noexcept;
  BandScratch& operator=(BandScratch&&) noexcept;
  struct Levels;  // defined where find_band is

 private:
  friend BandLeaves find_band(const DepthFrame&, const MapGrids&, const IntegrationOptions&,
                              BandScratch*);
  std::unique_ptr<Levels> levels_;
};
// `scratch` (null: buffers of this call only) gives the result no other state: same frame, same
// band.
BandLeaves find_band(const DepthFrame& frame, const MapGrids& grids,
                     const IntegrationOptions& options, BandScratch* scratch = nullptr);

// find_band(...).origins.
std::vector<openvdb::Coord> band_leaf_origins(const DepthFrame& frame, const MapGrids& grids,
                                              const IntegrationOptions& options);

// Labels of the frame for the association pass: which detection row (or none) each pixel shows.
struct LabelPass : SegmentLabels {
  const cv::Mat* segment_index = nullptr;  // CV_32S on the depth grid, -1 = void
};

struct IntegrationResult {
  association::Contingency contingency;
  SegmentBuffer voxel_segment;  // leaves x 512: segment seen by a visible voxel, -1 none
  LabelledMasks labelled;       // leaves x 8: which entries of voxel_segment hold a segment
  std::size_t newly_observed = 0;  // voxels this pass made active (observed for the first time)
};

// Pass 1: updates tsdf, weight, colour of every voxel of `leaves` that projects onto valid depth
// with sdf >= -truncation (and sdf <= truncation unless carving); with labels, records each
// visible voxel's segment and fills the contingency table. Parallel over leaves; exact integer
// accumulation keeps the result independent of the thread count. `boxes` (one mask per leaf, as
// BandLeaves::boxes; ignored when carving) restricts the work to the marked boxes: it must mark
// every voxel the band reaches, and find_band's do, so the result is the same as without.
// `recycled` lends its memory to the result's voxel_segment (pass the last frame's, moved).
IntegrationResult integrate_depth(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                  const DepthFrame& frame, const IntegrationOptions& options,
                                  const LabelPass* labels,
                                  const std::vector<std::uint64_t>* boxes = nullptr,
                                  SegmentBuffer recycled = {});

enum class VoteRule {
  kPaper,     // different id and W < w: id := new, W := w (eq. 1 of the paper)
  kReleased,  // different id and W < w: id := new, W := w - W (the released code)
};

enum class VoteWeight {
  kOne,   // w = 1 (the released code, through a bool cast)
  kTsdf,  // w = the voxel's TSDF weight after this frame (eq. 1 of the paper as written)
};

// What a vote pass changed, exact for any thread count: each id's voxel count (sorted by id, no
// zero entries), and for each id that some voxel flipped to, the box of those voxels' leaf origins.
struct VoteChanges {
  std::vector<std::pair<std::int32_t, std::int64_t>> counts;
  std::vector<std::pair<std::int32_t, openvdb::CoordBBox>> gained;  // sorted by id
};

// Pass 2: each visible voxel votes for instance_of_segment[its segment] (0 = no vote) with
// weight w: same id -> W += w; different and W >= w -> W -= w; different and W < w -> flip.
// `labelled` (as IntegrationResult::labelled) names the entries of voxel_segment to visit.
VoteChanges vote_instances(const std::vector<LeafSet>& leaves, const SegmentBuffer& voxel_segment,
                           const LabelledMasks& labelled,
                           const std::vector<std::int32_t>& instance_of_segment,
                           VoteWeight weighting, VoteRule rule);

// Gives every voxel holding an id i with 0 < i < into.size() and into[i] != 0 the id into[i]
// (instance weights kept), in one parallel pass over the instance grid's leaves. Returns the
// number of voxels relabelled.
std::int64_t relabel_instances(MapGrids& grids, const std::vector<std::int32_t>& into);
// The same for one instance `from` (> 0) whose voxels all lie in leaves with origins inside
// `origins`: only those leaves are visited (the whole grid when the box spans very many).
std::int64_t relabel_instance(MapGrids& grids, std::int32_t from, std::int32_t into,
                              const openvdb::CoordBBox& origins);

// Face contacts of the ids flagged in `of` (index = id; ids beyond it unflagged): for each voxel
// holding a flagged id and each of its 6 neighbours holding another positive id, one count for
// (id, neighbour's id). Exact for any thread count.
std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t> instance_contacts(
    const MapGrids& grids, const std::vector<char>& of);

// Face contacts of instance `of`'s voxels, which all lie in leaves with origins inside `origins`:
// with instance `with`, and with any positive id other than `of`. Exact for any thread count.
struct InstanceContact {
  std::int64_t with = 0, with_any = 0;
};
InstanceContact instance_contact(const MapGrids& grids, std::int32_t of, std::int32_t with,
                                 const openvdb::CoordBBox& origins);

// Voxels per instance id over the whole map (index = id, size = max id + 1).
std::vector<std::int64_t> count_instance_voxels(const MapGrids& grids);
// Per instance id, the box of the leaf origins of the voxels holding it (index = id, size = max
// id + 1; an id holding none has an empty box).
std::vector<openvdb::CoordBBox> instance_extents(const MapGrids& grids);

// The eq. 1 transition on one voxel's (id, W) pair. Inline: vote_instances runs it per voxel.
inline void vote_once(std::int32_t& id, float& weight, std::int32_t observed, float w,
                      VoteRule rule) {
  if (observed == id) {
    weight += w;
  } else if (weight >= w) {
    weight -= w;
  } else {
    weight = rule == VoteRule::kPaper ? w : w - weight;
    id = observed;
  }
}

}  // namespace pvdb
