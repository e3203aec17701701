// Writes the seed corpus of every fuzz target: OUT/<target>/<seed>, small valid inputs made
// with the project's own writers, OpenCV and OpenVDB, so no binary seed files live in the
// repository.
// Usage: make_seeds OUT
#include <openvdb/io/File.h>

#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "grids/map_file.h"
#include "io/ply.h"
#include "tests/fuzz/fuzz_input.h"

namespace fs = std::filesystem;
using pvdb::fuzz::kPartSeparator;

namespace {
std::string encode(const std::string& extension, const cv::Mat& image) {
  std::vector<std::uint8_t> bytes;
  if (!cv::imencode(extension, image, bytes))
    throw std::runtime_error("cannot encode " + extension);
  return std::string(bytes.begin(), bytes.end());
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void put(const fs::path& out, const std::string& target, const std::string& name,
         const std::string& bytes) {
  fs::create_directories(out / target);
  std::ofstream(out / target / name, std::ios::binary).write(bytes.data(), bytes.size());
}

// A w x h image whose pixel (u, v) holds value(u, v) in every channel of `type`.
template <typename T>
cv::Mat pattern(int w, int h, int type, T (*value)(int, int)) {
  cv::Mat m(h, w, type);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u)
      for (int c = 0; c < m.channels(); ++c) m.ptr<T>(v)[u * m.channels() + c] = value(u, v);
  return m;
}

pvdb::Mesh quad_mesh() {
  pvdb::Mesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  mesh.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {9, 9, 9}};
  mesh.instances = {1, 1, 2, 0};
  mesh.labels = {5, 5, 1, 0};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  return mesh;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds OUT\n";
    return 2;
  }
  const fs::path out = argv[1];
  const fs::path scratch = pvdb::fuzz::scratch_dir();

  const cv::Mat depth = pattern<std::uint16_t>(4, 3, CV_16UC1, [](int u, int v) {
    return static_cast<std::uint16_t>(u == 0 ? 0 : 1000 + 10 * u + v);
  });
  const cv::Mat rgb = pattern<std::uint8_t>(
      4, 3, CV_8UC3, [](int u, int v) { return static_cast<std::uint8_t>(40 * u + 7 * v); });
  put(out, "fuzz_image", "depth.png", encode(".png", depth));
  put(out, "fuzz_image", "color.png", encode(".png", rgb));
  put(out, "fuzz_image", "color.jpg", encode(".jpg", rgb));
  put(out, "fuzz_image", "label8.png",
      encode(".png", pattern<std::uint8_t>(
                         4, 3, CV_8UC1, [](int u, int) { return static_cast<std::uint8_t>(u); })));

  put(out, "fuzz_pose", "pose.txt", "1 0 0 0.5\n0 0 -1 1\n0 1 0 2\n0 0 0 1\n");
  put(out, "fuzz_pose", "lost.txt",
      "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n");
  put(out, "fuzz_pose", "intrinsics3.txt", "577.5 0 319.5\n0 578.7 239.5\n0 0 1\n");
  put(out, "fuzz_trajectory", "groundtruth.txt",
      "# timestamp tx ty tz qx qy qz qw\n1305031102.1758 1.34 0.62 1.66 0.66 0.62 -0.29 -0.32\n");
  put(out, "fuzz_trajectory", "rgb.txt",
      "# color images\n1305031102.175304 rgb/1305031102.175304.png\n");
  put(out, "fuzz_trajectory", "traj.txt", "1 0 0 0.5 0 0 -1 1 0 1 0 2 0 0 0 1\n");
  put(out, "fuzz_trajectory", "trajectory.log", "0 0 1\n1 0 0 0.5\n0 0 -1 1\n0 1 0 2\n0 0 0 1\n");

  const std::string ascii_ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 9 9 9\n4 0 1 2 3\n";
  put(out, "fuzz_ply", "ascii.ply", ascii_ply);
  pvdb::write_ply(scratch / "binary.ply", quad_mesh());
  put(out, "fuzz_ply", "binary.ply", read_file(scratch / "binary.ply"));

  put(out, "fuzz_categories", "categories.json",
      R"({"categories": [{"id": 1, "name": "wall", "isthing": 0}, )"
      R"({"id": 5, "name": "chair", "isthing": 1}, {"id": 7, "name": "table", "isthing": true}]})");

  // COCO panoptic (imencode takes BGR; the id is R): ids 0 (void), 1 (chair), 2 (wall),
  // 3 (unknown category), 4 (not in the JSON), two columns each.
  cv::Mat panoptic(6, 8, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < 6; ++v)
    for (int u = 0; u < 8; ++u)
      panoptic.at<cv::Vec3b>(v, u) = cv::Vec3b(0, 0, static_cast<std::uint8_t>((u + 1) / 2));
  put(out, "fuzz_panoptic_segmentation", "frame",
      R"({"segments_info": [{"id": 1, "category_id": 5, "score": 0.9}, {"id": 2, "category_id": 1}, )"
      R"({"id": 3, "category_id": 77}]})" +
          kPartSeparator + encode(".png", panoptic));

  const cv::Mat raw_labels = pattern<std::uint16_t>(8, 6, CV_16UC1, [](int u, int v) {
    return static_cast<std::uint16_t>(v < 2 ? 1 : (u < 4 ? 2 : 3));
  });
  const cv::Mat instances = pattern<std::uint8_t>(
      8, 6, CV_8UC1, [](int u, int v) { return static_cast<std::uint8_t>(v < 2 ? 0 : 1 + u / 4); });
  put(out, "fuzz_scannet_2d", "frame",
      "id\traw_category\tcategory\tcount\tnyu40id\n1\twall\twall\t8\t1\n2\tchair\tchair\t4\t5\n"
      "3\tfloor\tfloor\t4\t2\n" +
          kPartSeparator + encode(".png", raw_labels) + kPartSeparator + encode(".png", instances));

  put(out, "fuzz_scannet_gt", "scene",
      ascii_ply + kPartSeparator + R"({"segIndices": [10, 10, 20, 30]})" + kPartSeparator +
          R"({"segGroups": [{"objectId": 0, "label": "chair", "segments": [10]}, )"
          R"({"objectId": 1, "label": "floor", "segments": [20, 30]}]})");

  // Point sequences: calib | poses | scan | labels (KITTI), categories | pose | PLY (points/).
  {
    const float points[2][4] = {{5, 0, 0, 0.5f}, {0, 6, -1, 0.1f}};
    const std::uint32_t labels[2] = {10u | (3u << 16), 40u};
    put(out, "fuzz_point_sequence", "kitti",
        "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: 0 -1 0 0 0 0 -1 0 1 0 0 0\n" + kPartSeparator +
            "1 0 0 0 0 1 0 0 0 0 1 0\n" + kPartSeparator +
            std::string(reinterpret_cast<const char*>(points), sizeof points) + kPartSeparator +
            std::string(reinterpret_cast<const char*>(labels), sizeof labels));
    put(out, "fuzz_point_sequence", "points",
        R"({"categories": [{"id": 1, "name": "car", "isthing": 1}, {"id": 9, "name": "road", "isthing": 0}]})" +
            kPartSeparator + "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n" + kPartSeparator +
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
            "property float z\nproperty int label\nproperty int instance\nproperty float score\n"
            "end_header\n1 2 3 1 4 0.5\n0 0 -2 9 0 1\n");
  }

  pvdb::MapFile map;
  map.grids = pvdb::MapGrids::create(pvdb::MapSettings{0.05, 0.15, false});
  const auto leaves = map.grids.touch_leaves({openvdb::Coord(0, 0, 0)});
  for (int i = 0; i < 3; ++i) {
    leaves[0].tsdf->setValueOn(i, 0.01f * i);
    leaves[0].weight->setValueOn(i, 1.0f);
    leaves[0].instance->setValueOn(i, 1);
    leaves[0].instance_weight->setValueOn(i, 1.0f);
  }
  map.instances_json = R"({"1": {"5": 3}})";
  pvdb::save_map(scratch / "map.vdb", map);
  put(out, "fuzz_map", "map.vdb", read_file(scratch / "map.vdb"));
  // The same grids as OpenVDB's own tools write them: io::File (grid offsets, statistics and
  // delayed-load metadata), with an instance grid; and zip-compressed half floats.
  openvdb::GridPtrVec grids{map.grids.tsdf, map.grids.weight, map.grids.instance,
                            map.grids.instance_weight};
  openvdb::GridBase::Ptr instance = map.grids.weight->copyGrid();  // shares weight's tree
  instance->setName("weight_instance");
  grids.push_back(instance);
  openvdb::MetaMap meta;
  meta.insertMeta("format_version", openvdb::Int32Metadata(pvdb::kMapFormatVersion));
  meta.insertMeta("voxel_size", openvdb::DoubleMetadata(0.05));
  meta.insertMeta("truncation", openvdb::DoubleMetadata(0.15));
  openvdb::io::File((scratch / "file.vdb").string()).write(grids, meta);
  put(out, "fuzz_map", "file.vdb", read_file(scratch / "file.vdb"));
  for (const auto& grid : grids) grid->setSaveFloatAsHalf(true);
  openvdb::io::File zipped((scratch / "half_zip.vdb").string());
  zipped.setCompression(openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
  zipped.write(grids, meta);
  put(out, "fuzz_map", "half_zip.vdb", read_file(scratch / "half_zip.vdb"));
  return 0;
}
