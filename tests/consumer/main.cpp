// An out-of-tree user of the installed package (tests/CMakeLists.txt, test install_consumer):
// integrates one exact depth image of a plane, half of it a thing and half stuff, through
// PanopticVDB::panopticvdb, then checks the answers known in advance: every mesh vertex on the
// plane within 0.05 voxel, the mesh spanning the camera's view, each half carrying its own
// instance and label, the map surviving save/load, and the installed CLI (PanopticVDB::cli)
// reporting the package version and the saved map's voxel count. Exits non-zero on any miss.
// Usage: consumer WORK_DIR
#include <sys/wait.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "engine/mapper.h"

namespace {

int failures = 0;

void check(bool ok, const std::string& what) {
  if (!ok) {
    std::cerr << "FAIL: " << what << "\n";
    ++failures;
  }
}

// Runs a shell command; returns its stdout and sets `status` to its exit status.
std::string run(const std::string& command, int& status) {
  std::string out;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) {
    status = -1;
    return out;
  }
  char buffer[4096];
  for (std::size_t n; (n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;) out.append(buffer, n);
  const int raw = ::pclose(pipe);
  status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: consumer WORK_DIR\n";
    return 2;
  }
  const std::filesystem::path work = argv[1];
  std::filesystem::create_directories(work);

  // A 160x120 camera looking at a plane 1.2345 m in front of it (exact depth), posed off the
  // world axes so the plane cuts the voxel grid obliquely. The camera-frame SDF of a
  // fronto-parallel plane is linear, so marching cubes puts vertices on it up to float rounding.
  const double vs = 0.02, plane_depth = 1.2345;
  pvdb::Intrinsics k;
  k.fx = k.fy = 140;
  k.cx = 79.5;
  k.cy = 59.5;
  k.width = 160;
  k.height = 120;
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  pose.topLeftCorner<3, 3>() = rotation;
  pose.topRightCorner<3, 1>() = Eigen::Vector3d(0.3, -0.2, 0.5);

  // Left half (x < cx): a chair (thing, category 5); right half: a wall (stuff, category 1).
  const int kChair = 5, kWall = 1;
  pvdb::SegmentationFrame segmentation;
  segmentation.segments = {{kChair, true, 1.0f}, {kWall, false, 1.0f}};
  segmentation.segment_index = cv::Mat(k.height, k.width, CV_32S);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) segmentation.segment_index.at<int>(v, u) = u < k.cx ? 0 : 1;

  pvdb::MapperOptions options;
  options.voxel_size = vs;
  options.with_color = false;
  pvdb::Mapper mapper(options);
  pvdb::FrameInput frame;
  frame.depth = cv::Mat(k.height, k.width, CV_32F, cv::Scalar(plane_depth));
  frame.intrinsics = k;
  frame.camera_to_world = pose;
  frame.segmentation = &segmentation;
  const pvdb::FrameStats stats = mapper.integrate(frame);
  check(stats.valid_pixels == static_cast<std::size_t>(k.width * k.height),
        "every pixel valid, got " + std::to_string(stats.valid_pixels));
  check(stats.new_instances == 1 && stats.stuff_segments == 1,
        "one new thing and one stuff segment, got " + std::to_string(stats.new_instances) +
            " and " + std::to_string(stats.stuff_segments));

  const pvdb::Mesh mesh = mapper.mesh(pvdb::MeshColor::kInstance);
  // The view covers 1.41 x 1.06 m at that depth: some 3700 voxel faces, each cut by the plane.
  const double width = plane_depth * k.width / k.fx, height = plane_depth * k.height / k.fy;
  check(mesh.vertices.size() > 0.8 * width * height / (vs * vs),
        "mesh of " + std::to_string(mesh.vertices.size()) + " vertices");
  check(mesh.instances.size() == mesh.vertices.size() && mesh.labels.size() == mesh.vertices.size(),
        "an instance and a label per vertex");
  const Eigen::Vector3d t = pose.topRightCorner<3, 1>();
  double worst = 0, min_x = 1e9, max_x = -1e9, min_y = 1e9, max_y = -1e9;
  std::set<int> chair_ids, wall_ids;
  int wrong_labels = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3d c = rotation.transpose() * (mesh.vertices[i].cast<double>() - t);
    worst = std::max(worst, std::abs(c.z() - plane_depth));
    min_x = std::min(min_x, c.x()), max_x = std::max(max_x, c.x());
    min_y = std::min(min_y, c.y()), max_y = std::max(max_y, c.y());
    if (i >= mesh.instances.size() || i >= mesh.labels.size()) continue;
    // Away from the seam (2 voxels), each half holds its segment's instance and class.
    if (c.x() < -2 * vs) {
      chair_ids.insert(mesh.instances[i]);
      wrong_labels += mesh.labels[i] != kChair;
    } else if (c.x() > 2 * vs) {
      wall_ids.insert(mesh.instances[i]);
      wrong_labels += mesh.labels[i] != kWall;
    }
  }
  check(worst < 0.05 * vs, "a vertex " + std::to_string(worst) + " m off the plane");
  // The mesh spans the view, less the cubes at the image edge that lack observed corners.
  check(max_x - min_x > 0.9 * width && max_x - min_x < width + 2 * vs,
        "mesh width " + std::to_string(max_x - min_x) + " m, view " + std::to_string(width) + " m");
  check(
      max_y - min_y > 0.9 * height && max_y - min_y < height + 2 * vs,
      "mesh height " + std::to_string(max_y - min_y) + " m, view " + std::to_string(height) + " m");
  check(chair_ids.size() == 1 && wall_ids.size() == 1 && *chair_ids.begin() != 0 &&
            *wall_ids.begin() != 0 && *chair_ids.begin() != *wall_ids.begin(),
        "one nonzero instance id per half");
  check(wrong_labels == 0, std::to_string(wrong_labels) + " vertices with the other half's label");
  const pvdb::InstanceTable& table = mapper.instances();
  check(table.size() == 2 && !chair_ids.empty() && table.is_thing(*chair_ids.begin()) &&
            !wall_ids.empty() && !table.is_thing(*wall_ids.begin()),
        "the instance table holds the chair (thing) and the wall (stuff)");

  // Save and load through the library: the same map.
  const std::filesystem::path map_path = work / "map.vdb";
  mapper.save(map_path);
  const pvdb::Mapper loaded = pvdb::Mapper::load(map_path);
  check(loaded.observed_voxel_count() == mapper.observed_voxel_count() &&
            loaded.leaf_count() == mapper.leaf_count() &&
            loaded.mesh(pvdb::MeshColor::kInstance).vertices.size() == mesh.vertices.size() &&
            loaded.instances().size() == table.size(),
        "the loaded map equals the saved one");

  // The installed command line: its version is the package's, and it reads the map saved here.
  int status = 0;
  const std::string cli = std::string("'") + PVDB_CLI + "'";
  const std::string version = run(cli + " --version", status);
  check(status == 0 && version == "panopticvdb " PVDB_PACKAGE_VERSION "\n",
        "`panopticvdb --version` printed '" + version + "' (status " + std::to_string(status) +
            "), package version " PVDB_PACKAGE_VERSION);
  const std::string info_text = run(cli + " info '" + map_path.string() + "'", status);
  const nlohmann::json info = nlohmann::json::parse(info_text, nullptr, false);
  check(status == 0 && info.is_object() &&
            info.value("observed_voxels", std::size_t{0}) == mapper.observed_voxel_count() &&
            info.value("instances", 0) == 2,
        "`panopticvdb info` reported " + info_text + " (status " + std::to_string(status) +
            "), the library " + std::to_string(mapper.observed_voxel_count()) + " voxels");

  if (failures) {
    std::cerr << failures << " checks failed\n";
    return 1;
  }
  std::cout << "consumer: " << mesh.vertices.size() << " vertices within " << worst
            << " m of the plane; " << mapper.observed_voxel_count()
            << " voxels; instances and CLI as expected\n";
  return 0;
}
