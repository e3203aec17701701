#pragma once
// One frame's evidence that two map instances are parts of one object, for online merging.
// Pure functions of a frame's Contingency and its association; the engine keeps the counts.
#include <cstdint>
#include <utility>
#include <vector>

#include "association/contingency.h"

namespace pvdb::association {

struct MergeOptions {
  // A target is "inside" a detection when C >= coverage * M_t, all its visible voxels: a large
  // instance seen mostly at void pixels is not inside the small detection holding its few
  // labelled ones (M'_t would say it is).
  double coverage = 0.5;
  double union_margin = 0.1;     // the union's IoU' must beat the best part's by this much
  // ... or close this share of the best part's shortfall 1 - IoU' (0 = off): a small piece wholly
  // inside the detection of a large one adds little IoU' but takes away most of what was missing.
  double deficit_share = 0.3;
  // Targets with fewer visible labelled voxels are never counted covered together; seen apart
  // they count whatever their size (two detections matched them: the LAP found each worth a match).
  std::int64_t min_voxels = 10;
  int min_together = 3;          // frames with one detection covering both, at least
  double apart_ratio = 1.5;      // together must reach apart_ratio x the frames seen apart
  // ... counting the frames apart whose two detections touched (shared a voxel face) too. Off,
  // they do not count: a segmenter's split of one object touches along the cut, which on LiDAR
  // streets (cars split in two, 0.5 m gaps between cars) sets split halves apart from two
  // objects, but in rooms two objects side by side touch as well (the engine measures it).
  bool count_touching_apart = true;
  // Each id must have been matched in at least this many frames: a young id is more often the
  // start of a separation (an object leaving a map instance that held two) than a duplicate.
  int min_matched_frames = 4;
  // ... or first seen at least this many frames ago, in the sequence's frame numbers (so 30 / N
  // integrated frames with --frame-step N; 0 = off): an id this old that few frames matched is a
  // stale piece of an object whose detections cover it, not an object coming apart.
  int min_age_frames = 30;
  // The map's geometry: of the face contacts the smaller id's voxels make with other instances,
  // at least this share must be with the larger id (0 = off). Two parts of one object share a
  // long boundary; two objects side by side (two chairs, a lamp on a table) touch in a few
  // places and mostly border the floor, walls and other things. The engine measures it.
  double min_contact_share = 0.25;
  // ... unless the pair's votes name one class, no frame saw them apart or excluded one while
  // the other was carried, and at least half the detections covering both carried one of them:
  // the two sides of one object, seen from opposite views, share no face, and nothing says they
  // are two (two chairs each seen alone beside the other are excluded; two stale pieces covered
  // by the detections of a third id belong to that one, which the contact rule finds).
  bool contact_unless_unexcluded = true;
};

using IdPair = std::pair<std::int32_t, std::int32_t>;  // first < second

struct PairEvidence {
  // Pairs of targets that one detection covers (each mostly inside it), and whose union explains
  // the detection better than either part by union_margin in IoU', or closes deficit_share of the
  // best part's shortfall (sorted, distinct).
  std::vector<IdPair> together;
  // Those of them whose covering detection carries one of the two (sorted, distinct).
  std::vector<IdPair> together_carried;
  // Pairs of targets matched to two different detections of this frame (sorted, distinct).
  std::vector<IdPair> apart;
  // Pairs (a, b) with a carried by a detection while b, a target carried by none, was in view
  // with at least min_voxels visible voxels (the untouched instances too) of which less than
  // `coverage` lay inside that detection, or b was born this frame from another detection: the
  // segmenter saw a and left b out (sorted, distinct).
  std::vector<IdPair> excluded;
};

// O(D * T + matched^2 + D * (T + untouched + born)). instance_for_detection: the id each
// detection carries this frame, a matched target or one born for it (0 = none: nothing of it was
// in view).
// The IoUs use N'_d, M'_t when measured, else N_d, M_t. Throws std::invalid_argument when
// check(table) fails or instance_for_detection is not of size D.
PairEvidence pair_evidence(const Contingency& table,
                           const std::vector<std::int32_t>& instance_for_detection,
                           const MergeOptions& options);

// One id of a pair: the frames it was matched in, and the sequence frames since it was first seen.
struct MergeCandidate {
  int matched_frames = 0, age_frames = 0;
};

// The merge decision on a pair's counts and its two ids. A pair never covered together
// (together == 0) never merges, whatever min_together says. The age rule holds only for a pair
// whose votes name one class (same_class): a stale piece of one object has that object's class,
// where an old id of another class beside it (a sink in a counter) is another object.
bool should_merge(int together, int apart, const MergeCandidate& a, const MergeCandidate& b,
                  bool same_class, const MergeOptions& options);

}  // namespace pvdb::association
