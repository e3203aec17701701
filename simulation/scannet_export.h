#pragma once
// Writers for the files of ScanNet's layout (exported frames and 3D ground truth), each written
// atomically (io/atomic_file.h); every failure is an InputError naming the file.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "io/categories.h"
#include "simulation/scene.h"
#include "simulation/segmentation_errors.h"

namespace pvdb::sim {

// PNG of a CV_8U/CV_16U single-channel image or a CV_8UC3 image given in RGB order.
void write_png(const std::filesystem::path& path, const cv::Mat& image);
// JPEG (quality 95) of a CV_8UC3 RGB image.
void write_jpg(const std::filesystem::path& path, const cv::Mat& rgb);
// A 4x4 matrix as text, one row per line (pose/N.txt, intrinsic/*.txt).
void write_matrix(const std::filesystem::path& path, const Eigen::Matrix4d& m);

// COCO panoptic: RGB PNG with id = R + 256 G + 65536 B (0 void) and
// {"segments_info": [{"id", "category_id", "isthing", "iscrowd", "area"}]}.
void write_panoptic(const std::filesystem::path& png, const std::filesystem::path& json,
                    const PanopticImage& panoptic);
// {"categories": [{"id", "name", "isthing"}]}.
void write_categories_json(const std::filesystem::path& path, const CategorySet& categories);

// SCENE_vh_clean_2.ply: binary little endian, vertex `x y z` float + `red green blue alpha`
// uchar, faces `vertex_indices` (list uchar int), as ScanNet ships it.
void write_scannet_mesh(const std::filesystem::path& path,
                        const std::vector<Eigen::Vector3f>& vertices,
                        const std::vector<Rgb>& colors,
                        const std::vector<std::array<std::int32_t, 3>>& faces);
// SCENE_vh_clean_2.0.010000.segs.json: {"sceneId", "segIndices": [segment per vertex]}.
void write_segments_json(const std::filesystem::path& path, const std::string& scene,
                         const std::vector<std::int32_t>& segment_of_vertex);

struct SegGroup {
  int object_id = 0;
  std::string label;  // raw category name
  std::vector<int> segments;
};
// SCENE.aggregation.json: {"sceneId", "appId", "segGroups": [{"id", "objectId", "label",
// "segments"}]}.
void write_aggregation_json(const std::filesystem::path& path, const std::string& scene,
                            const std::vector<SegGroup>& groups);

// A label table in ScanNet v2 TSV layout (id, raw_category, category, count, nyu40id, ...),
// with `count` the number of objects of each raw category; nyu40 class names from `categories`.
void write_label_table(const std::filesystem::path& path, const std::vector<RawCategory>& rows,
                       const std::vector<int>& counts, const CategorySet& categories);

}  // namespace pvdb::sim
