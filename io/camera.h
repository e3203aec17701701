#pragma once
// Pinhole intrinsics of an image grid (OpenCV convention: x right, y down, z forward; pixel
// centres at integer coordinates). A plain value; its one reader throws InputError naming the
// file, never returns a half-read matrix.
#include <string>

namespace pvdb {

struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;

  // The intrinsics of the same camera resampled to round(width*s) x round(height*s) pixels.
  Intrinsics scaled(double s) const;
  bool valid() const { return fx > 0 && fy > 0 && width > 0 && height > 0; }
};

// Reads a 3x3 (7-Scenes) or 4x4 (ScanNet) K matrix from a text file; width and height are left 0.
// Throws InputError naming the file when it is missing or malformed.
Intrinsics read_intrinsics_matrix(const std::string& path);

}  // namespace pvdb
