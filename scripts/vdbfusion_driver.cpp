// Bench tooling for scripts/bench_lidar, not part of the product: integrates a KITTI-layout
// sequence (velodyne/NNNNNN.bin, calib.txt with Tr, poses.txt in camera 0's frame) with
// PRBonn/vdbfusion's VDBVolume, as its examples/cpp/kitti_pipeline.cpp does, and times it.
// bench_lidar compiles this file against vdbfusion's sources unpacked from
// ../shared/vendor/vdbfusion-*.tar.gz into a cache folder outside the repository.
//
// Conventions as panopticvdb's KITTI reader and vdbfusion's KITTIOdometry.cpp: the sensor pose
// is Tr^-1 * pose * Tr; points outside [min_range, max_range] of the sensor (norm in the sensor
// frame) are dropped, the rest moved to the world, and the ray origin is the pose's translation.
// The weighting is vdbfusion's constant 1, no space carving (its kitti.yaml).
//
// Usage: vdbfusion_driver --sequence DIR --json OUT.json [--mesh OUT.ply] [--vdb OUT.vdb]
//        [--voxel-size 0.1] [--truncation 0.3] [--min-range 2] [--max-range 70]
//        [--max-frames N] [--min-weight 5] [--no-fill-holes]
// The JSON holds per-scan means of read, preprocess (range filter + transform) and integrate
// (VDBVolume::Integrate, the part vdbfusion's pipeline times), the CPU time of the integration,
// mesh and .vdb export times, and the map's size. Errors: one line on stderr, exit 1.
#include <time.h>

#include <Eigen/Core>
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "vdbfusion/VDBVolume.h"

namespace fs = std::filesystem;

namespace {

struct Options {
  fs::path sequence, json, mesh, vdb;
  double voxel_size = 0.1, truncation = 0.3, min_range = 2.0, max_range = 70.0;
  double min_weight = 5.0;  // kitti.yaml
  bool fill_holes = true;   // kitti.yaml
  int max_frames = 0;
};

[[noreturn]] void fail(const std::string& what) { throw std::runtime_error(what); }

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-fill-holes") {
      o.fill_holes = false;
      continue;
    }
    if (i + 1 >= argc) fail(a + ": needs a value");
    const std::string v = argv[++i];
    if (a == "--sequence")
      o.sequence = v;
    else if (a == "--json")
      o.json = v;
    else if (a == "--mesh")
      o.mesh = v;
    else if (a == "--vdb")
      o.vdb = v;
    else if (a == "--voxel-size")
      o.voxel_size = std::stod(v);
    else if (a == "--truncation")
      o.truncation = std::stod(v);
    else if (a == "--min-range")
      o.min_range = std::stod(v);
    else if (a == "--max-range")
      o.max_range = std::stod(v);
    else if (a == "--min-weight")
      o.min_weight = std::stod(v);
    else if (a == "--max-frames")
      o.max_frames = std::stoi(v);
    else
      fail(a + ": unknown option");
  }
  if (o.sequence.empty() || o.json.empty()) fail("--sequence and --json are required");
  return o;
}

Eigen::Matrix4d row_3x4(const std::vector<double>& v, const fs::path& file) {
  if (v.size() != 12) fail(file.string() + ": expected 12 numbers a line");
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[4 * r + c];
  return m;
}

Eigen::Matrix4d read_tr(const fs::path& calib) {
  std::ifstream in(calib);
  if (!in) fail(calib.string() + ": cannot open");
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string key;
    s >> key;
    if (key != "Tr:" && key != "Tr_velo_to_cam:") continue;
    std::vector<double> v;
    for (double x; s >> x;) v.push_back(x);
    return row_3x4(v, calib);
  }
  fail(calib.string() + ": no Tr line");
}

std::vector<Eigen::Matrix4d> read_sensor_poses(const fs::path& dir) {
  const Eigen::Matrix4d tr = read_tr(dir / "calib.txt"), tr_inv = tr.inverse();
  std::ifstream in(dir / "poses.txt");
  if (!in) fail((dir / "poses.txt").string() + ": cannot open");
  std::vector<Eigen::Matrix4d> poses;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::vector<double> v;
    for (double x; s >> x;) v.push_back(x);
    if (v.empty()) continue;
    poses.push_back(tr_inv * row_3x4(v, dir / "poses.txt") * tr);
  }
  return poses;
}

std::vector<Eigen::Vector3f> read_bin(const fs::path& file) {
  std::ifstream in(file, std::ios::binary | std::ios::ate);
  if (!in) fail(file.string() + ": cannot open");
  const std::streamsize bytes = in.tellg();
  if (bytes % 16 != 0) fail(file.string() + ": size is not a multiple of 16 bytes");
  std::vector<float> v(static_cast<std::size_t>(bytes / 4));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(v.data()), bytes);
  std::vector<Eigen::Vector3f> points(v.size() / 4);
  for (std::size_t i = 0; i < points.size(); ++i)
    points[i] = Eigen::Vector3f(v[4 * i], v[4 * i + 1], v[4 * i + 2]);
  return points;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double process_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

void write_atomically(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) fail(tmp.string() + ": cannot write");
  }
  fs::rename(tmp, path);
}

void write_mesh(const fs::path& path, const std::vector<Eigen::Vector3d>& vertices,
                const std::vector<Eigen::Vector3i>& faces) {
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(vertices.size()) +
      "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
      std::to_string(faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  const std::size_t header = ply.size();
  ply.resize(header + 12 * vertices.size() + 13 * faces.size());
  char* p = ply.data() + header;
  for (const Eigen::Vector3d& v : vertices) {
    const float xyz[3] = {static_cast<float>(v.x()), static_cast<float>(v.y()),
                          static_cast<float>(v.z())};
    std::copy_n(reinterpret_cast<const char*>(xyz), 12, p);
    p += 12;
  }
  for (const Eigen::Vector3i& f : faces) {
    *p++ = 3;
    const int idx[3] = {f.x(), f.y(), f.z()};
    std::copy_n(reinterpret_cast<const char*>(idx), 12, p);
    p += 12;
  }
  write_atomically(path, ply);
}

int run(const Options& o) {
  const std::vector<Eigen::Matrix4d> poses = read_sensor_poses(o.sequence);
  std::vector<fs::path> scans;
  for (const auto& e : fs::directory_iterator(o.sequence / "velodyne"))
    if (e.path().extension() == ".bin") scans.push_back(e.path());
  std::sort(scans.begin(), scans.end());
  std::size_t n = std::min(scans.size(), poses.size());
  if (o.max_frames > 0) n = std::min(n, static_cast<std::size_t>(o.max_frames));
  if (n == 0) fail(o.sequence.string() + ": no scans with poses");

  openvdb::initialize();
  vdbfusion::VDBVolume volume(static_cast<float>(o.voxel_size), static_cast<float>(o.truncation),
                              false);
  double read_s = 0, preprocess_s = 0, integrate_s = 0, integrate_cpu_s = 0, max_integrate_s = 0;
  std::size_t points_in = 0, points_kept = 0;
  const auto start = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < n; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    const std::vector<Eigen::Vector3f> raw = read_bin(scans[i]);
    read_s += seconds_since(t0);

    t0 = std::chrono::steady_clock::now();
    std::vector<Eigen::Vector3d> points;
    points.reserve(raw.size());
    const Eigen::Matrix4d& pose = poses[i];
    for (const Eigen::Vector3f& p : raw) {
      const Eigen::Vector3d q = p.cast<double>();
      const double r = q.norm();
      if (r > o.max_range || r < o.min_range) continue;
      points.push_back(pose.topLeftCorner<3, 3>() * q + pose.topRightCorner<3, 1>());
    }
    const Eigen::Vector3d origin = pose.topRightCorner<3, 1>();
    preprocess_s += seconds_since(t0);
    points_in += raw.size();
    points_kept += points.size();

    t0 = std::chrono::steady_clock::now();
    const double c0 = process_cpu_seconds();
    if (!points.empty()) volume.Integrate(points, origin, [](float /*unused*/) { return 1.0f; });
    integrate_cpu_s += process_cpu_seconds() - c0;
    const double dt = seconds_since(t0);
    integrate_s += dt;
    max_integrate_s = std::max(max_integrate_s, dt);
  }
  const double loop_s = seconds_since(start);

  double vdb_s = -1, mesh_s = -1;
  std::size_t vertices = 0, faces = 0;
  if (!o.vdb.empty()) {
    const auto t0 = std::chrono::steady_clock::now();
    const fs::path tmp = o.vdb.string() + ".tmp";
    openvdb::io::File(tmp.string()).write({volume.tsdf_, volume.weights_});
    fs::rename(tmp, o.vdb);
    vdb_s = seconds_since(t0);
  }
  if (!o.mesh.empty()) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto [v, f] = volume.ExtractTriangleMesh(o.fill_holes, static_cast<float>(o.min_weight));
    write_mesh(o.mesh, v, f);
    mesh_s = seconds_since(t0);
    vertices = v.size(), faces = f.size();
  }

  const double k = 1000.0 / static_cast<double>(n);
  char json[2048];
  std::snprintf(
      json, sizeof json,
      "{\n \"scans\": %zu,\n \"points_read\": %zu,\n \"points_integrated\": %zu,\n"
      " \"voxel_size\": %g,\n \"truncation\": %g,\n \"min_range\": %g,\n \"max_range\": %g,\n"
      " \"ms_per_scan\": {\"read\": %.4f, \"preprocess\": %.4f, \"integrate\": %.4f},\n"
      " \"integrate_max_ms\": %.4f,\n \"integrate_cpu_ms_per_scan\": %.4f,\n"
      " \"loop_seconds\": %.4f,\n \"mesh_ms\": %.3f,\n \"vdb_ms\": %.3f,\n"
      " \"mesh_min_weight\": %g,\n \"mesh_fill_holes\": %s,\n"
      " \"mesh\": {\"vertices\": %zu, \"faces\": %zu},\n"
      " \"map\": {\"active_voxels\": %llu, \"leaves\": %llu, \"memory_bytes\": %llu}\n}\n",
      n, points_in, points_kept, o.voxel_size, o.truncation, o.min_range, o.max_range, read_s * k,
      preprocess_s * k, integrate_s * k, max_integrate_s * 1000, integrate_cpu_s * k, loop_s,
      mesh_s * 1000, vdb_s * 1000, o.min_weight, o.fill_holes ? "true" : "false", vertices, faces,
      static_cast<unsigned long long>(volume.tsdf_->activeVoxelCount()),
      static_cast<unsigned long long>(volume.tsdf_->tree().leafCount()),
      static_cast<unsigned long long>(volume.tsdf_->memUsage() + volume.weights_->memUsage()));
  write_atomically(o.json, json);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::cerr << "vdbfusion_driver: " << e.what() << "\n";
    return 1;
  }
}
