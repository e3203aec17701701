#pragma once
// A model of a LiDAR panoptic segmenter's output for one scan, made from the exact per-point
// labels (the point counterpart of segmentation_errors.h). At strength 0 the output is the
// exact labelling with random per-scan instance ids; at strength s > 0, independently per scan:
//  - thing objects of one class whose points come within 0.5 m of each other merge, p = 0.4 s
//    per pair (under-segmentation);
//  - thing segments are missed (unlabelled), p = s (0.05 + 0.6 exp(-points / 150)): small and
//    far objects far more often;
//  - thing segments take a confusable class (car <-> truck, bicycle <-> motorcycle,
//    person <-> bicyclist), p = 0.12 s;
//  - thing segments of 150+ points split in two across their major horizontal axis, p = 0.15 s;
//  - stuff points take a neighbouring class (road <-> sidewalk, terrain <-> vegetation,
//    building <-> fence, pole <-> trunk), p = 0.04 s per point;
// and thing instance ids are random non-zero 16-bit numbers in every scan, unique within it.
// Every random draw comes from the Rng passed in, so its state fixes the output.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "simulation/random.h"

namespace pvdb::sim {

// semantic: SemanticKITTI raw ids; object: a stable id per object (things > 0, stuff 0).
// Returns the predicted labels, semantic | instance << 16, one per point.
std::vector<std::uint32_t> predict_point_labels(const std::vector<Eigen::Vector3f>& points,
                                                const std::vector<int>& semantic,
                                                const std::vector<int>& object, double strength,
                                                Rng& rng);

}  // namespace pvdb::sim
