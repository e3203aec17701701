#pragma once
// A hand-held-like camera path through the free space of a scene: it tours the scene's rooms
// (loops inside each, A* through door openings between them), is smoothed, keeps the camera
// between min and max height above the floor and at least `clearance` from every surface in
// its height band (min_height - clearance .. max_height + headroom), and sweeps yaw, pitch and roll
// smoothly so walls, floor and furniture are all seen. Poses are camera-to-world in the OpenCV
// camera convention (x right, y down, z forward); the world is +Z up. The same scene and options
// (seed included) give the same path.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "simulation/scene.h"

namespace pvdb::sim {

struct CameraPathOptions {
  int frames = 300;
  std::uint64_t seed = 0;
  double min_height = 1.4, max_height = 1.7;  // camera centre above scene.floor_z
  double clearance = 0.45;  // horizontal metres from any vertex in the camera's height band
  double headroom = 0.35;   // the band reaches this far above max_height (door lintels at 2.1 m)
};

// Throws InputError naming the scene when it has no free space for the camera.
std::vector<Eigen::Matrix4d> generate_camera_path(const Scene& scene,
                                                  const CameraPathOptions& options);

}  // namespace pvdb::sim
