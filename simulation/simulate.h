#pragma once
// `panopticvdb simulate` as a library call: renders a scene along a camera path and writes a
// ScanNet-layout RGB-D sequence with exact 2D labels, predicted-style COCO panoptic
// segmentations, and the scene's 3D ground truth in ScanNet's own files:
//   color/N.jpg  depth/N.png (uint16 mm)  pose/N.txt (camera-to-world)
//   intrinsic/intrinsic_{depth,color}.txt  intrinsic/extrinsic_{depth,color}.txt (identity)
//   label-filt/N.png (uint16 raw category ids of labels.combined.tsv)
//   instance-filt/N.png (objectId + 1, 0 none; uint8, or uint16 when a scene has > 254 objects)
//   panoptic/N.png + N.json, panoptic_categories.json (ScanNet 20 classes, nyu40 ids)
//   SCENE_vh_clean_2.ply, SCENE_vh_clean_2.0.010000.segs.json, SCENE.aggregation.json,
//   labels.combined.tsv (ScanNet v2 label table layout)
// The 3D ground truth holds the faces seen in at least one frame, as a real scan's mesh holds
// only what the sensor saw. Frames are made in parallel; the output bytes do not depend on the
// thread count.
#include <cstdint>
#include <filesystem>
#include <string>

#include "io/scannet_gt.h"
#include "simulation/scene.h"
#include "simulation/segmentation_errors.h"

namespace pvdb::sim {

struct SimulationOptions {
  std::filesystem::path out;
  std::uint64_t seed = 0;
  int frames = 300;
  int width = 640, height = 480;
  bool noise = true;                 // depth noise model (depth_noise.h); off: exact depth in mm
  double segmentation_errors = 0.5;  // strength of the segmentation error model, 0 = exact
  // > 0: the coherent error model, each error held for episodes of this many frames (see
  // segmentation_errors.h); 0: errors independent per frame.
  int error_episode_frames = 0;
  bool detector_errors = false;  // also clutter, truncated masks, shifted borders (same header)
  unsigned error_kinds = kAllErrors;  // ErrorKind bits: the kinds of error applied
  double missed_stuff = 0;  // share of missed things labelled as the stuff around them (else void)
};

struct SimulationSummary {
  int frames = 0;
  std::size_t objects = 0;                          // in the scene
  std::size_t scene_vertices = 0, scene_faces = 0;  // of the whole scene
  std::size_t gt_vertices = 0, gt_faces = 0;        // of the written (observed) ground truth
  std::size_t gt_objects = 0;                       // objects with observed faces
  double seconds = 0;
};

// Throws InputError for an unwritable output directory or options out of range
// (frames < 1, image size outside 8..4096, negative error strength).
SimulationSummary simulate(const Scene& scene, const SimulationOptions& options);

// A Scene from labelled ScanNet ground truth (read_scannet_gt): one object per GT instance
// (things per objectId, stuff one per class), named by its class; void vertices become one
// unlabelled object (category 0). The camera tour covers the free space of the whole mesh.
Scene scene_from_scannet(const ScanNetScene& gt);

}  // namespace pvdb::sim
