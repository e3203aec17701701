#pragma once
// Readers of per-frame 2D panoptic segmentations, mapped onto the depth camera's grid:
//  - COCO panoptic: DIR/N.png (segment id = R + 256 G + 65536 B, 0 = void) + DIR/N.json
//    ({"segments_info": [{"id", "category_id", "score"?}]}), categories from a CategorySet;
//  - ScanNet 2D ground truth: label-filt/N.png (uint16 raw ids, mapped to the category set
//    through a LabelTable) + instance-filt/N.png (uint8 objectId + 1, 0 = none); stuff is one
//    segment per class, things one segment per instance id.
// Missing or undecodable files throw InputError naming the file. Content problems (unknown
// categories, ids missing from the JSON) make the segment void and add a warning.
#include <filesystem>
#include <memory>
#include <string>

#include "io/camera.h"
#include "io/categories.h"
#include "io/label_table.h"
#include "io/segmentation.h"

namespace pvdb {

class SegmentationReader {
 public:
  virtual ~SegmentationReader() = default;
  // Segmentation of frame `number` on the grid of `depth_k`. Label images of another size are
  // mapped nearest-neighbour through `label_k` (the colour camera's intrinsics; width 0 means
  // "given for the label image's own size").
  virtual SegmentationFrame read(int number, const Intrinsics& depth_k,
                                 const Intrinsics& label_k) const = 0;
};

std::unique_ptr<SegmentationReader> make_panoptic_reader(const std::filesystem::path& dir,
                                                         CategorySet categories);
std::unique_ptr<SegmentationReader> make_scannet_gt_reader(const std::filesystem::path& sequence,
                                                           LabelTable table,
                                                           CategorySet categories);

// The reader reconstruct's --segmentation KIND (none | panoptic | scannet-gt) opens for the
// sequence at `root`, with --segmentation-dir, --categories and --label-map (empty: defaults);
// null for none. Throws InputError naming the option or file.
std::unique_ptr<SegmentationReader> open_segmentation_reader(const std::string& kind,
                                                             const std::filesystem::path& root,
                                                             const std::string& dir,
                                                             const std::string& categories,
                                                             const std::string& label_map);

// Maps a CV_32S label image onto the depth grid through `label_k` (the colour camera; scaled per
// axis to the label image's size when its width/height are known); identity when the label image
// has the depth grid's size and the same intrinsics (or `label_k` is unset).
cv::Mat labels_on_depth_grid(const cv::Mat& labels, const Intrinsics& depth_k,
                             const Intrinsics& label_k, int fill);

}  // namespace pvdb
