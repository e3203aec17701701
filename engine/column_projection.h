#pragma once
// Pass 1's projection of voxel centres, in one place so that tests can replay it voxel by voxel:
// each leaf's origin goes to the camera frame in double, and the eight voxels of a column
// (x, y, z = 0..7) are offset from it and projected in float. Float rounding moves a pixel
// coordinate by a few 1e-7 of the image width and a depth by about 1e-6 m at 10 m, inside the
// band's margins (1e-3 + 5e-7 x width pixels, 1e-4 m).
#include <Eigen/Core>

#include "io/camera.h"

namespace pvdb::detail {

class VoxelProjection {
 public:
  VoxelProjection(const Eigen::Matrix4d& camera_to_world, double voxel_size, const Intrinsics& k)
      : to_cam_(camera_to_world.topLeftCorner<3, 3>().transpose()),
        t_(camera_to_world.topRightCorner<3, 1>()),
        vs_(voxel_size),
        step_x_(to_cam_.col(0) * voxel_size),
        step_y_(to_cam_.col(1) * voxel_size),
        step_z_(to_cam_.col(2) * voxel_size),
        fx_(static_cast<float>(k.fx)),
        fy_(static_cast<float>(k.fy)),
        cx_(static_cast<float>(k.cx)),
        cy_(static_cast<float>(k.cy)) {}

  // Camera-frame position of the voxel centre at index (i, j, k) = a leaf origin.
  Eigen::Vector3d leaf_base(int i, int j, int k) const {
    return to_cam_ * (Eigen::Vector3d(i, j, k) * vs_ - t_);
  }

  // The column (x, y) of the leaf whose leaf_base is `base`.
  struct Column {
    float bx, by, bz, sx, sy, sz, fx, fy, cx, cy;
    // Depth along the camera axis of voxel z of the column, and its pixel coordinates (pixel
    // centres at integers; meaningless when the depth is not positive).
    float project(int z, float& fu, float& fv) const {
      const float px = bx + z * sx, py = by + z * sy, pz = bz + z * sz;
      const float inv = 1.0f / pz;
      fu = fx * px * inv + cx;
      fv = fy * py * inv + cy;
      return pz;
    }
  };
  Column column(const Eigen::Vector3d& base, int x, int y) const {
    const Eigen::Vector3d c = base + step_x_ * x + step_y_ * y;
    return {static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()),
            static_cast<float>(step_z_.x()), static_cast<float>(step_z_.y()),
            static_cast<float>(step_z_.z()), fx_, fy_, cx_, cy_};
  }

 private:
  Eigen::Matrix3d to_cam_;
  Eigen::Vector3d t_;
  double vs_;
  Eigen::Vector3d step_x_, step_y_, step_z_;
  float fx_, fy_, cx_, cy_;
};

}  // namespace pvdb::detail
