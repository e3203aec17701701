#pragma once
// A small deterministic z-buffer triangle rasterizer. Chosen over Embree or OSMesa because the
// simulator needs (1) the exact triangle - hence object and class - under every pixel centre,
// with a watertight fill rule so shared edges give neither holes nor double coverage, (2) the same
// bytes on every run and thread count, and (3) no extra dependency; a few hundred thousand small
// triangles per frame rasterize in milliseconds. Pixel centres sit at integer coordinates
// (io/camera.h); depth is the camera-frame z of the surface, interpolated perspective-correctly
// (exact for planar triangles up to rounding).
#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>

#include "io/camera.h"
#include "io/mesh.h"
#include "simulation/scene.h"

namespace pvdb::sim {

struct Camera {
  Intrinsics intrinsics;
  Eigen::Matrix4d camera_to_world = Eigen::Matrix4d::Identity();  // x right, y down, z forward
  double near = 0.05, far = 20.0;                                 // metres along z
};

struct RenderBuffers {
  cv::Mat depth;  // CV_32F metres, 0 where no surface
  cv::Mat face;   // CV_32S index of the visible face, -1 where no surface
};

// Rasterizes the scene's faces (skipping chunks outside the view frustum). Serial and
// deterministic: ties in depth keep the face that comes first.
RenderBuffers render_scene(const Scene& scene, const Camera& camera);

// The same for any triangle mesh.
RenderBuffers render_faces(const std::vector<Eigen::Vector3f>& vertices,
                           const std::vector<std::array<std::int32_t, 3>>& faces,
                           const Camera& camera);

// Colour image (CV_8UC3, RGB) of rendered buffers: per-vertex colours interpolated over each
// face, lit by ambient light plus a two-sided diffuse light from `light` (world direction towards
// the light); `background` where no surface.
cv::Mat shade(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Rgb>& colors,
              const std::vector<std::array<std::int32_t, 3>>& faces, const Camera& camera,
              const RenderBuffers& buffers, const Eigen::Vector3d& light, Rgb background);

// A picture of a mesh with per-vertex colours (e.g. the reconstructed panoptic mesh, coloured by
// instance) as CV_8UC3 RGB, lit from the camera's upper left. Throws std::invalid_argument when
// the mesh has no per-vertex colours.
cv::Mat render_mesh_rgb(const Mesh& mesh, const Camera& camera, Rgb background = {255, 255, 255});

// A camera of the given size looking down at 40 degrees on the whole mesh from one corner of its
// bounding box (+Z up), far enough to see all of it.
Camera overview_camera(const Mesh& mesh, int width, int height);

}  // namespace pvdb::sim
