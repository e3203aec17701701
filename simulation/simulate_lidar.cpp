#include "simulation/simulate_lidar.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <unordered_map>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/mesh.h"
#include "io/ply.h"
#include "io/semantic_kitti.h"
#include "simulation/point_segmentation_errors.h"
#include "simulation/random.h"

namespace pvdb::sim {

namespace fs = std::filesystem;

namespace {

enum Purpose : std::uint64_t { kPredicted = 21, kSecondPredicted = 22, kSecondNoise = 23 };

void validate(const LidarSimulationOptions& o) {
  if (o.scans < 0) throw InputError("--scans", "must be at least 0 (0: the whole route)");
  if (o.azimuth_steps < 16 || o.azimuth_steps > 20000)
    throw InputError("--azimuth-steps", "must be within 16..20000");
  if (!(o.segmentation_errors >= 0 && o.segmentation_errors <= 10))
    throw InputError("--seg-errors", "strength must be within 0..10");
  if (!(o.speed > 0) || !(o.scan_period > 0))
    throw InputError("--speed", "speed and scan period must be positive");
  if (!(o.gt_spacing >= 0) || !std::isfinite(o.gt_spacing))
    throw InputError("--gt-spacing", "must be positive (or 0 for the size's default)");
  if (!(o.gt_max_range > o.gt_min_range) || !std::isfinite(o.gt_max_range))
    throw InputError("--gt-max-range",
                     "must exceed the GT minimum range (" + std::to_string(o.gt_min_range) + " m)");
  if (o.second_sensor) {
    const Eigen::Matrix4d& e = o.second_to_first;
    const Eigen::Matrix3d r = e.topLeftCorner<3, 3>();
    if (!e.allFinite() ||
        (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-9 ||
        r.determinant() < 0 ||
        (e.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 0)
      throw InputError("--second-sensor", "extrinsics must be a finite rigid transform");
  }
}

void make_dir(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw InputError(dir.string(), "cannot create output directory (" +
                                       (ec ? ec.message() : std::string("not a directory")) + ")");
}

// `link` -> `target` (relative), replacing an older link; a real file or folder there is an error.
void make_link(const fs::path& target, const fs::path& link, bool directory) {
  std::error_code ec;
  if (fs::is_symlink(link)) fs::remove(link, ec);
  if (fs::exists(link))
    throw InputError(link.string(), "exists and is not a link (remove it or choose a new --out)");
  if (directory)
    fs::create_directory_symlink(target, link, ec);
  else
    fs::create_symlink(target, link, ec);
  if (ec) throw InputError(link.string(), "cannot create link (" + ec.message() + ")");
}

std::string row_3x4(const Eigen::Matrix4d& m) {
  std::string text;
  char buffer[40];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buffer, sizeof buffer, "%s%.12e", r || c ? " " : "",
                    std::abs(m(r, c)) < 1e-15 ? 0.0 : m(r, c));  // no -0, no 1e-18 round-off
      text += buffer;
    }
  return text;
}

std::string bytes_of(const void* data, std::size_t size) {
  return std::string(static_cast<const char*>(data), size);
}

// The key of the cube of `spacing` holding p (21 bits a coordinate).
std::uint64_t cell_key(const Eigen::Vector3d& p, double spacing) {
  std::uint64_t key = 0;
  for (int a = 0; a < 3; ++a) {
    const auto i = static_cast<std::int64_t>(std::floor(p[a] / spacing)) + (1 << 20);
    key = key << 21 | (static_cast<std::uint64_t>(i) & 0x1FFFFFu);
  }
  return key;
}

struct GtPoint {
  std::uint64_t key;
  Eigen::Vector3f position;
  std::int32_t label, instance;
};

// One sensor of the rig: where it writes and how it sits on the first.
struct RigSensor {
  fs::path dir;
  Eigen::Matrix4d to_first;  // sensor-to-first-sensor
  std::uint64_t noise_seed, predicted_purpose;
};

}  // namespace

Eigen::Matrix4d extrinsics_from(double x, double y, double z, double roll, double pitch,
                                double yaw) {
  const double k = M_PI / 180;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(yaw * k, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(pitch * k, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(roll * k, Eigen::Vector3d::UnitX()))
                                .matrix();
  m.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
  return m;
}

Eigen::Matrix4d kitti_velodyne_to_camera() {
  // Tr of KITTI odometry sequence 00 (calib.txt), as printed there.
  const double tr[12] = {4.276802385584e-04,  -9.999672484946e-01, -8.084491683471e-03,
                         -1.198459927713e-02, -7.210626507497e-03, 8.081198471645e-03,
                         -9.999413164504e-01, -5.403984729748e-02, 9.999738645903e-01,
                         4.859485810390e-04,  -7.206933692422e-03, -2.921968648686e-01};
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = tr[4 * r + c];
  return m;
}

Eigen::Matrix4d lidar_sensor_pose(const StreetScene& scene, const LidarSimulationOptions& o,
                                  const LidarModel& model, int n) {
  Eigen::Vector2d position;
  double heading = 0;
  scene.route_at(n * o.speed * o.scan_period, position, heading);
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose.topLeftCorner<3, 3>() = Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()).matrix();
  pose.topRightCorner<3, 1>() = Eigen::Vector3d(position.x(), position.y(), model.mount_height);
  return pose;
}

LidarSimulationSummary simulate_lidar(const LidarSimulationOptions& options) {
  LidarSimulationOptions o = options;
  validate(o);
  const auto start = std::chrono::steady_clock::now();
  const StreetScene scene = generate_street(o.seed, o.size, o.town_blocks);
  const StreetRaycaster caster(scene);
  LidarModel model = LidarModel::hdl64e();
  model.azimuth_steps = o.azimuth_steps;
  if (!o.noise) model.range_noise = 0, model.dropout = -1;  // every return, exact ranges
  if (o.gt_spacing == 0) o.gt_spacing = o.size == StreetSize::kStreet ? 0.05 : 0.10;

  LidarSimulationSummary summary;
  summary.route_length = scene.route_length();
  const double step = o.speed * o.scan_period;
  const int available = static_cast<int>(std::floor(summary.route_length / step + 1e-9)) + 1;
  if (o.scans > available) {
    char text[160];
    std::snprintf(text, sizeof text,
                  "%d scans need %.1f m of route; the route is %.1f m long (at most %d scans)",
                  o.scans, (o.scans - 1) * step, summary.route_length, available);
    throw InputError("--scans", text);
  }
  const int scans = o.scans > 0 ? o.scans : available;
  summary.scans = scans;
  summary.driven = (scans - 1) * step;
  summary.objects = scene.objects.size();
  for (const StreetObject& obj : scene.objects) summary.things += obj.instance > 0;

  std::vector<RigSensor> rig{{o.out, Eigen::Matrix4d::Identity(), o.seed, kPredicted}};
  if (o.second_sensor)
    rig.push_back({o.out / "sensor1", o.second_to_first, stream_seed(o.seed, kSecondNoise),
                   kSecondPredicted});
  for (const RigSensor& sensor : rig) {
    make_dir(sensor.dir / "velodyne");
    make_dir(sensor.dir / "labels");
    make_dir(sensor.dir / "predicted" / "labels");
    make_link("../velodyne", sensor.dir / "predicted" / "velodyne", true);
    make_link("../calib.txt", sensor.dir / "predicted" / "calib.txt", false);
    make_link("../poses.txt", sensor.dir / "predicted" / "poses.txt", false);
    make_link("../times.txt", sensor.dir / "predicted" / "times.txt", false);
  }

  const Eigen::Matrix4d tr = kitti_velodyne_to_camera(), tr_inv = tr.inverse();
  std::vector<Eigen::Matrix4d> poses(scans);
  for (int n = 0; n < scans; ++n) poses[n] = lidar_sensor_pose(scene, o, model, n);
  const Eigen::Matrix4d world_inv = poses[0].inverse();  // scene -> first sensor frame
  {
    const char* p[4] = {
        "7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 "
        "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
        "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00",
        "7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 "
        "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
        "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00",
        "7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 "
        "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 "
        "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03",
        "7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 "
        "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 "
        "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03"};
    for (const RigSensor& sensor : rig) {
      std::string calib;
      for (int k = 0; k < 4; ++k) calib += "P" + std::to_string(k) + ": " + p[k] + "\n";
      // Tr_s = Tr * E_s: this sensor to camera 0, through the first sensor.
      calib += "Tr: " + row_3x4(tr * sensor.to_first) + "\n";
      write_text_atomically(sensor.dir / "calib.txt", calib);
    }
    std::string pose_text, times;
    char buffer[32];
    for (int n = 0; n < scans; ++n) {
      pose_text += row_3x4(tr * (world_inv * poses[n]) * tr_inv) + "\n";
      std::snprintf(buffer, sizeof buffer, "%.6e\n", n * o.scan_period);
      times += buffer;
    }
    write_text_atomically(o.out / "poses.txt", pose_text);
    write_text_atomically(o.out / "times.txt", times);
    for (std::size_t s = 1; s < rig.size(); ++s) {
      make_link("../poses.txt", rig[s].dir / "poses.txt", false);
      make_link("../times.txt", rig[s].dir / "times.txt", false);
    }
  }

  // Scans in batches (scan n of sensor s is job n * sensors + s): parallel within a batch, the
  // GT merged in job order after it.
  const int sensors = static_cast<int>(rig.size()), jobs = scans * sensors;
  std::unordered_map<std::uint64_t, std::uint32_t> gt_cell;
  std::vector<GtPoint> gt;
  double raycast = 0;
  const int batch = 16;
  std::vector<std::vector<GtPoint>> batch_gt(batch);
  std::vector<std::size_t> batch_points(batch);
  std::vector<double> batch_seconds(batch);
  for (int first = 0; first < jobs; first += batch) {
    const int last = std::min(jobs, first + batch);
    tbb::parallel_for(
        tbb::blocked_range<int>(first, last, 1), [&](const tbb::blocked_range<int>& r) {
          for (int job = r.begin(); job != r.end(); ++job) {
            const int n = job / sensors;
            const RigSensor& sensor = rig[job % sensors];
            const Eigen::Matrix4d pose = poses[n] * sensor.to_first;
            const auto t0 = std::chrono::steady_clock::now();
            const std::vector<LidarPoint> points =
                lidar_scan(caster, scene, model, pose, sensor.noise_seed, n);
            batch_seconds[job - first] =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::string bin(points.size() * 16, '\0'), labels(points.size() * 4, '\0');
            std::vector<Eigen::Vector3f> sensor_points(points.size());
            std::vector<int> semantic(points.size()), object(points.size());
            for (std::size_t i = 0; i < points.size(); ++i) {
              const LidarPoint& p = points[i];
              const float xyzr[4] = {p.sensor.x(), p.sensor.y(), p.sensor.z(), p.reflectance};
              std::memcpy(&bin[16 * i], xyzr, 16);
              const StreetObject& obj = scene.objects[p.object];
              const std::uint32_t label = static_cast<std::uint32_t>(obj.semantic) |
                                          static_cast<std::uint32_t>(obj.instance) << 16;
              std::memcpy(&labels[4 * i], &label, 4);
              sensor_points[i] = p.sensor, semantic[i] = obj.semantic, object[i] = obj.instance;
            }
            Rng rng(stream_seed(o.seed, sensor.predicted_purpose, static_cast<std::uint64_t>(n)));
            const std::vector<std::uint32_t> predicted =
                predict_point_labels(sensor_points, semantic, object, o.segmentation_errors, rng);
            char name[32];
            std::snprintf(name, sizeof name, "%06d", n);
            write_text_atomically(sensor.dir / "velodyne" / (std::string(name) + ".bin"), bin);
            write_text_atomically(sensor.dir / "labels" / (std::string(name) + ".label"), labels);
            write_text_atomically(
                sensor.dir / "predicted" / "labels" / (std::string(name) + ".label"),
                bytes_of(predicted.data(), 4 * predicted.size()));
            // GT candidates: exact hits within the range limits, first per cell of this scan.
            std::vector<GtPoint>& cand = batch_gt[job - first];
            cand.clear();
            std::unordered_map<std::uint64_t, char> seen;
            const Eigen::Vector3d origin = pose.topRightCorner<3, 1>();
            for (const LidarPoint& p : points) {
              const double range = (p.exact - origin).norm();
              if (range < o.gt_min_range || range > o.gt_max_range) continue;
              const Eigen::Vector3d q = (world_inv * p.exact.homogeneous()).head<3>();
              const std::uint64_t key = cell_key(q, o.gt_spacing);
              if (!seen.emplace(key, 1).second) continue;
              const StreetObject& obj = scene.objects[p.object];
              const int train = semantic_kitti_train_id(static_cast<std::uint32_t>(obj.semantic));
              cand.push_back({key, q.cast<float>(), std::max(0, train), obj.instance});
            }
            batch_points[job - first] = points.size();
          }
        });
    for (int job = first; job < last; ++job) {
      summary.points += batch_points[job - first];
      raycast += batch_seconds[job - first];
      for (const GtPoint& g : batch_gt[job - first])
        if (gt_cell.emplace(g.key, static_cast<std::uint32_t>(gt.size())).second) gt.push_back(g);
    }
  }
  Mesh mesh;
  mesh.vertices.reserve(gt.size());
  for (const GtPoint& g : gt) {
    mesh.vertices.push_back(g.position);
    mesh.labels.push_back(g.label);
    mesh.instances.push_back(g.instance);
    // SemanticKITTI-like colours: things warm, ground grey, structures brown, plants green.
    const std::uint8_t shade = static_cast<std::uint8_t>(60 + (g.instance * 53) % 180);
    std::array<std::uint8_t, 3> c{128, 128, 128};
    if (g.instance > 0)
      c = {255, shade, 40};
    else if (g.label == 13 || g.label == 14)
      c = {160, 110, 60};
    else if (g.label == 15 || g.label == 17)
      c = {60, 170, 60};
    else if (g.label == 18 || g.label == 19 || g.label == 16)
      c = {230, 230, 80};
    else if (g.label == 11)
      c = {200, 120, 200};
    mesh.colors.push_back(c);
  }
  write_ply(o.out / "gt_points.ply", mesh);
  summary.gt_points = gt.size();
  summary.raycast_seconds = raycast;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace pvdb::sim
