#pragma once
// The SemanticKITTI class table as semantic-kitti.yaml defines it: the raw label ids of a
// `.label` file, their names, and the learning map onto the 19 train classes (1..19; 0 =
// unlabeled). Moving classes map onto their static classes, outlier, other-structure and
// other-object onto unlabeled, bus and on-rails onto other-vehicle, lane-marking onto road.
#include <cstdint>

#include "io/categories.h"

namespace pvdb {

// The 19 train classes with their train ids; car, bicycle, motorcycle, truck, other-vehicle,
// person, bicyclist and motorcyclist (1..8) are things, road .. traffic-sign (9..19) stuff.
CategorySet semantic_kitti_categories();

// The train id (0..19) of a raw semantic id, or -1 when the raw id is not in the table.
int semantic_kitti_train_id(std::uint32_t raw_semantic_id);

}  // namespace pvdb
