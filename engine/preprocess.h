#pragma once
// Frame preprocessing: depth range and resolution control. Images come in on the depth camera's
// grid and leave on the (possibly decimated) integration grid. Pure functions of their inputs.
#include <opencv2/core.hpp>

#include "io/camera.h"

namespace pvdb {

struct PreprocessOptions {
  double scale = 1.0;      // of the depth image; pixel stride k is scale 1/k
  double depth_min = 0.1;  // metres; depth outside [min, max] is invalid
  double depth_max = 5.0;
};

// Nearest-neighbour resampling of `image` (any type) to `out_k`'s size: output pixel centres map
// through the continuous image coordinates of `in_k` (pixel centres at integers).
cv::Mat resample_nearest(const cv::Mat& image, const Intrinsics& in_k, const Intrinsics& out_k);

// Writes `depth` (CV_32F metres) to `out` with invalid and out-of-range values set to 0; `out`
// keeps its buffer across calls when the size is unchanged (no per-frame page faults).
void clip_depth(const cv::Mat& depth, double depth_min, double depth_max, cv::Mat& out);

}  // namespace pvdb
