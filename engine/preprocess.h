#pragma once
// Frame preprocessing: depth range and resolution control. Images come in on the depth camera's
// grid and leave on the (possibly decimated) integration grid. Pure functions of their inputs.
#include <cstddef>
#include <opencv2/core.hpp>
#include <vector>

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

// What clip_depth counts on its way: the valid pixels it leaves, and for a segment-index image on
// the same grid (ids 0 .. n - 1 count, -1 is void) each segment's valid pixels.
struct PixelCounts {
  std::size_t valid = 0;
  std::vector<int> segment;   // valid pixels per segment id (n entries, none without segments)
  bool out_of_range = false;  // some pixel holds an id other than -1 outside [0, n)
};

// Writes `depth` (CV_32F metres) to `out` with invalid and out-of-range values set to 0, and counts
// the pixels in the same parallel pass over the rows (integer sums: the same for any thread
// count). `out` keeps its buffer across calls when the size is unchanged (no per-frame page
// faults). `segments` (CV_32S, depth's size) may be null.
PixelCounts clip_depth(const cv::Mat& depth, double depth_min, double depth_max, cv::Mat& out,
                       const cv::Mat* segments = nullptr, int num_segments = 0);

}  // namespace pvdb
