#pragma once
// `panopticvdb simulate --sensor lidar` as a library call: a car drives a procedural street or
// town (street_scene.h) at `speed`, its spinning LiDAR (lidar.h) takes one scan per
// `scan_period`, and the run is written as a SemanticKITTI sequence:
//   velodyne/NNNNNN.bin   float32 x y z reflectance, sensor frame (x forward, y left, z up)
//   labels/NNNNNN.label   exact labels: uint32 semantic raw id | instance << 16 (stable per object)
//   calib.txt             P0..P3 and Tr (velodyne to camera 0) of KITTI odometry sequence 00
//   poses.txt             camera-0 poses, KITTI's convention: pose_n = Tr * V_0^-1 V_n * Tr^-1,
//                         V_n the sensor-to-world pose, so pose_0 = I and Tr^-1 pose_n Tr is the
//                         sensor pose in the first scan's sensor frame (what io/point_sequence
//                         reads); times.txt, one time a line
//   predicted/            a sequence of its own for `reconstruct --segmentation points`:
//                         velodyne, calib.txt, poses.txt and times.txt link to the ones above,
//                         labels/ holds the predicted-style labels (point_segmentation_errors.h)
//   gt_points.ply         the 3D ground truth for `evaluate --gt-points`: the exact hits of all
//                         scans within [gt_min_range, gt_max_range] of the sensor, thinned to the
//                         first hit per cube of `gt_spacing`, in the first scan's sensor frame,
//                         with vertex label (SemanticKITTI train id, 0 void) and instance (things'
//                         object ids, 0 for stuff)
//   sensor1/              with a second sensor (`second_sensor`): its own sequence of the same
//                         scans' times, its calib.txt's Tr = Tr * E (E: second-to-first sensor),
//                         poses.txt and times.txt linked to the first's (camera-0 poses hold for
//                         every sensor), labels/ and predicted/labels/ (its own error draws).
//                         gt_points.ply then holds the hits of both sensors.
// Scans run in parallel; the output bytes do not depend on the thread count.
#include <cstdint>
#include <filesystem>

#include "simulation/lidar.h"
#include "simulation/street_scene.h"

namespace pvdb::sim {

struct LidarSimulationOptions {
  std::filesystem::path out;
  std::uint64_t seed = 0;
  StreetSize size = StreetSize::kStreet;
  int town_blocks = kDefaultTownBlocks;  // town: N x N blocks of 90 m (street_scene.h)
  int scans = 0;                         // 0: the whole route
  int azimuth_steps = 2000;
  bool noise = true;  // range noise and dropouts; off: exact ranges, every return
  double segmentation_errors = 0.5;
  double speed = 10.0, scan_period = 0.1;          // m/s, s
  double gt_spacing = 0;                           // metres; 0: 0.05 for street, 0.10 for town
  double gt_min_range = 2.0, gt_max_range = 70.0;  // reconstruct's KITTI defaults
  // A second sensor of the same model on the rig: its pose in the first sensor's frame.
  bool second_sensor = false;
  Eigen::Matrix4d second_to_first = Eigen::Matrix4d::Identity();
};

// The rigid transform of x, y, z (metres) and roll, pitch, yaw (degrees, R = Rz Ry Rx).
Eigen::Matrix4d extrinsics_from(double x, double y, double z, double roll, double pitch,
                                double yaw);

struct LidarSimulationSummary {
  int scans = 0;
  std::size_t points = 0;   // returns written, all scans
  std::size_t objects = 0;  // in the scene (stuff classes count once)
  std::size_t things = 0;
  std::size_t gt_points = 0;
  double route_length = 0, driven = 0;  // metres
  double seconds = 0, raycast_seconds = 0;
};

// Throws InputError for an unwritable output directory or options out of range (negative
// scans, more scans than the route holds, town blocks outside 1..20, azimuth steps
// outside 16..20000, error strength outside 0..10, a non-positive speed, period or GT spacing,
// second-sensor extrinsics that are not a finite rigid transform).
LidarSimulationSummary simulate_lidar(const LidarSimulationOptions& options);

// The sensor-to-world pose of scan n (world = the scene's frame) and KITTI's Tr used for it.
Eigen::Matrix4d lidar_sensor_pose(const StreetScene& scene, const LidarSimulationOptions& options,
                                  const LidarModel& model, int n);
Eigen::Matrix4d kitti_velodyne_to_camera();

}  // namespace pvdb::sim
