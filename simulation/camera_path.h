#pragma once
// A hand-held-like camera path through the free space of a scene: it tours the scene's rooms
// (loops inside each, A* through door openings between them), is smoothed, keeps the camera
// between min and max height above the floor and at least `clearance` from every surface in
// that height band, and sweeps yaw, pitch and roll smoothly so walls, floor and furniture are
// all seen. Poses are camera-to-world in the OpenCV camera convention (x right, y down,
// z forward); the world is +Z up.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "simulation/scene.h"

namespace pvdb::sim {

struct CameraPathOptions {
  int frames = 300;
  std::uint64_t seed = 0;
  double min_height = 1.4, max_height = 1.7;  // camera centre above scene.floor_z
  double clearance = 0.45;                    // metres from any vertex in the height band
};

// Throws InputError naming the scene when it has no free space for the camera.
std::vector<Eigen::Matrix4d> generate_camera_path(const Scene& scene, const CameraPathOptions& options);

}  // namespace pvdb::sim
