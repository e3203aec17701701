#include "engine/preprocess.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace pvdb {

cv::Mat resample_nearest(const cv::Mat& image, const Intrinsics& in_k, const Intrinsics& out_k) {
  if (out_k.width == image.cols && out_k.height == image.rows) return image;
  cv::Mat out(out_k.height, out_k.width, image.type());
  const std::size_t elem = image.elemSize();
  std::vector<int> src_u(out_k.width);
  for (int u = 0; u < out_k.width; ++u) {
    const double x = (u - out_k.cx) / out_k.fx * in_k.fx + in_k.cx;
    src_u[u] = std::clamp(static_cast<int>(std::lround(x)), 0, image.cols - 1);
  }
  for (int v = 0; v < out_k.height; ++v) {
    const double y = (v - out_k.cy) / out_k.fy * in_k.fy + in_k.cy;
    const int sv = std::clamp(static_cast<int>(std::lround(y)), 0, image.rows - 1);
    const std::uint8_t* in = image.ptr<std::uint8_t>(sv);
    std::uint8_t* o = out.ptr<std::uint8_t>(v);
    for (int u = 0; u < out_k.width; ++u) std::memcpy(o + u * elem, in + src_u[u] * elem, elem);
  }
  return out;
}

void clip_depth(const cv::Mat& depth, double depth_min, double depth_max, cv::Mat& out) {
  out.create(depth.rows, depth.cols, CV_32F);
  const float lo = static_cast<float>(depth_min), hi = static_cast<float>(depth_max);
  // Rows in parallel: one of the few per-pixel passes outside the parallel stages.
  tbb::parallel_for(tbb::blocked_range<int>(0, out.rows, 16),
                    [&](const tbb::blocked_range<int>& r) {
                      // Locals (not captures, which the stores might alias), so the row loop
                      // vectorises.
                      const float low = lo, high = hi;
                      const int cols = out.cols;
                      for (int v = r.begin(); v != r.end(); ++v) {
                        const float* in = depth.ptr<float>(v);
                        float* d = out.ptr<float>(v);
                        for (int u = 0; u < cols; ++u)
                          d[u] = in[u] >= low && in[u] <= high ? in[u] : 0.0f;
                      }
                    });
}

}  // namespace pvdb
