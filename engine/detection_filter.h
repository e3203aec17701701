#pragma once
// Drops outlier voxels of each detection (DBSCAN or a Gaussian interval, association/outliers.h)
// after pass 1: they are unlabelled for the vote and removed from the contingency table, which
// stays consistent (association::check). Internal to the engine (pulls in OpenVDB); the result
// does not depend on the thread count.
#include <cstdint>
#include <vector>

#include "association/contingency.h"
#include "association/outliers.h"
#include "engine/label_tally.h"
#include "grids/map_grids.h"

namespace pvdb {

// voxel_segment: leaves x 512 segment per visible voxel (-1 none); labels.detection_of_segment
// maps a segment to its contingency row, labels.weight_cap says how the weight tallies were
// capped. Detection moments, when present, are refitted to the kept voxels (metres,
// `voxel_size`). Returns the number of voxels dropped.
std::size_t filter_detection_outliers(const std::vector<LeafSet>& leaves,
                                      SegmentBuffer& voxel_segment, const SegmentLabels& labels,
                                      association::Contingency& table,
                                      const association::OutlierOptions& options,
                                      double voxel_size);

}  // namespace pvdb
