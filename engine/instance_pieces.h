#pragma once
// Whether voxel sets lie apart in 3D: two detections of one frame (a part found beside the
// detection that matched its target touches it when a segmenter split one object, and lies apart
// when one id holds two objects), and an id's separate pieces in the map (two chairs one merged
// 2D detection gave one id), which are then split, one id per large piece.
#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "engine/label_tally.h"
#include "grids/map_grids.h"

namespace pvdb {

// For each (a, b) of `pairs`: the face contacts between the voxels that showed segment a and
// those that showed segment b this frame (`leaves`, `voxel_segment` and `labelled` as pass 1 left
// them). Exact integer sums, the same for any thread count.
std::vector<std::int64_t> segment_contacts(const std::vector<LeafSet>& leaves,
                                           const SegmentBuffer& voxel_segment,
                                           const LabelledMasks& labelled,
                                           const std::vector<std::pair<int, int>>& pairs);

// A piece moved to a new id: the id it left, its new id, its voxels and the box of its leaves'
// origins.
struct SplitPiece {
  std::int32_t from = 0, into = 0;
  std::int64_t voxels = 0;
  openvdb::CoordBBox origins;
};

// Splits every id flagged in `of` (index = id) into its pieces, the 26-connected sets of active
// voxels holding it (voxels that share a face, an edge or a corner are in one piece). Each piece
// but the largest that holds at least `min_share` (in (0, 1]) of the id's voxels takes the id
// `new_id(id)` returns, instance weights kept; smaller pieces stay. Pieces are visited by id, then
// by size (ties: the piece met first in leaf order), so the new ids and voxels are the same for
// any thread count. Returns the pieces moved, in that order. Throws
// std::invalid_argument for a share outside (0, 1].
std::vector<SplitPiece> split_disconnected_instances(
    MapGrids& grids, const std::vector<char>& of, double min_share,
    const std::function<std::int32_t(std::int32_t)>& new_id);

}  // namespace pvdb
