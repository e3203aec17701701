#include "engine/preprocess.h"

#include <tbb/enumerable_thread_specific.h>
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

PixelCounts clip_depth(const cv::Mat& depth, double depth_min, double depth_max, cv::Mat& out,
                       const cv::Mat* segments, int num_segments) {
  out.create(depth.rows, depth.cols, CV_32F);
  const float lo = static_cast<float>(depth_min), hi = static_cast<float>(depth_max);
  const int n = segments ? num_segments : 0;
  struct Local {
    std::size_t valid = 0;
    std::vector<int> segment;
    bool out_of_range = false;
  };
  tbb::enumerable_thread_specific<Local> locals([n] { return Local{0, std::vector<int>(n, 0)}; });
  // Rows in parallel: one of the few per-pixel passes outside the parallel stages, so each row is
  // clipped and counted while it is in the cache.
  tbb::parallel_for(tbb::blocked_range<int>(0, out.rows, 16),
                    [&](const tbb::blocked_range<int>& r) {
                      Local& local = locals.local();
                      // Locals (not captures, which the stores might alias), so the row loop
                      // vectorises.
                      const float low = lo, high = hi;
                      const int cols = out.cols;
                      const unsigned num = static_cast<unsigned>(n);
                      int* counts = local.segment.data();
                      std::size_t valid = 0;
                      bool bad = false;
                      for (int v = r.begin(); v != r.end(); ++v) {
                        const float* in = depth.ptr<float>(v);
                        float* d = out.ptr<float>(v);
                        int row_valid = 0;
                        for (int u = 0; u < cols; ++u) {
                          const float kept = in[u] >= low && in[u] <= high ? in[u] : 0.0f;
                          d[u] = kept;
                          row_valid += kept > 0.0f;
                        }
                        valid += static_cast<std::size_t>(row_valid);
                        if (!segments) continue;
                        // Counted in runs of one segment: an increment per pixel would wait on the
                        // previous pixel's store to the same counter.
                        const int* row = segments->ptr<int>(v);
                        int run_segment = -1, run = 0;
                        for (int u = 0; u < cols; ++u) {
                          const bool known = static_cast<unsigned>(row[u]) < num;
                          bad |= !known && row[u] != -1;
                          const int counted = known && d[u] > 0 ? row[u] : -1;
                          if (counted != run_segment) {
                            if (run_segment >= 0) counts[run_segment] += run;
                            run_segment = counted;
                            run = 0;
                          }
                          ++run;
                        }
                        if (run_segment >= 0) counts[run_segment] += run;
                      }
                      local.valid += valid;
                      local.out_of_range |= bad;
                    });
  PixelCounts total;
  total.segment.assign(n, 0);
  for (const Local& local : locals) {
    total.valid += local.valid;
    total.out_of_range |= local.out_of_range;
    for (int s = 0; s < n; ++s) total.segment[s] += local.segment[s];
  }
  return total;
}

}  // namespace pvdb
