#pragma once
// A spinning multi-beam LiDAR over a StreetScene, with an exact ray caster: every ray is
// intersected analytically with the ground plane, the yawed boxes and the vertical cylinders
// (double precision), found through a uniform 2D grid of cells walked in ray order (2D DDA),
// so a hit is the true first intersection, not one on a tessellation.
// The default model is HDL-64E-like: 64 beams, 32 from +2 to -8.33 degrees and 32 from -8.83 to
// -24.8 degrees, 2000 azimuth steps per turn, 120 m range, 2 cm Gaussian range noise, random
// dropouts (3 % plus more with range). A scan is taken at one pose (no motion during the sweep,
// as de-skewed scans). Noise and dropouts come from a hash of (seed, scan, ray), so a scan is the
// same whatever the thread count or order. Sensor frame: x forward, y left, z up (KITTI's).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "simulation/street_scene.h"

namespace pvdb::sim {

struct RayHit {
  double range = 0;  // metres along the unit ray; valid only when object >= 0
  int object = -1;   // index into StreetScene::objects, -1 = no hit within the range
};

class StreetRaycaster {
 public:
  explicit StreetRaycaster(const StreetScene& scene, double cell = 4.0);
  // First intersection of origin + t * direction (unit), 0 < t <= max_range.
  RayHit cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
              double max_range) const;

 private:
  const StreetScene& scene_;
  double cell_;
  Eigen::Vector2d lo_;
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> first_, items_;            // per cell: primitive indices
  std::vector<std::uint32_t> road_first_, road_items_;  // per cell: road rectangles
  int ground_object(const Eigen::Vector2d& p) const;
};

struct LidarModel {
  std::vector<double> elevations;  // degrees, one per beam
  int azimuth_steps = 2000;
  double max_range = 120.0;
  double range_noise = 0.02;  // metres, Gaussian sigma; 0 = exact
  double dropout = 0.03;      // base probability of a missing return, + 0.1 (r / max_range)^2
  double mount_height = 1.73;

  static LidarModel hdl64e();
};

struct LidarPoint {
  Eigen::Vector3f sensor;  // measured point in the sensor frame (with noise)
  Eigen::Vector3d exact;   // the true hit in the world frame
  float reflectance = 0;   // 0..1
  int object = -1;
};

// The rays of one turn in emission order (azimuth step, then beam), in the sensor frame; the
// azimuth runs from 0 (forward) counter-clockwise.
Eigen::Vector3d lidar_ray(const LidarModel& model, int beam, int step);

// One scan from `sensor_to_world` (a rigid transform). Rays without a return are left out.
// Parallel over azimuth steps; the result does not depend on the thread count.
std::vector<LidarPoint> lidar_scan(const StreetRaycaster& caster, const StreetScene& scene,
                                   const LidarModel& model, const Eigen::Matrix4d& sensor_to_world,
                                   std::uint64_t seed, int scan);

}  // namespace pvdb::sim
