#include "simulation/depth_noise.h"

#include <cmath>
#include <cstdint>

namespace pvdb::sim {

namespace {
std::uint16_t to_mm(double z) {
  const double mm = std::round(z * 1000.0);
  return mm >= 1 && mm <= 65534 ? static_cast<std::uint16_t>(mm) : 0;
}
}  // namespace

cv::Mat sense_depth(const cv::Mat& depth, const DepthNoise* noise, Rng& rng) {
  cv::Mat out(depth.rows, depth.cols, CV_16U, cv::Scalar(0));
  for (int v = 0; v < depth.rows; ++v) {
    const float* row = depth.ptr<float>(v);
    std::uint16_t* o = out.ptr<std::uint16_t>(v);
    for (int u = 0; u < depth.cols; ++u) {
      const double z = row[u];
      if (z <= 0) continue;
      if (!noise) {
        o[u] = to_mm(z);
        continue;
      }
      // Every pixel draws the same numbers whether or not it is kept, so one pixel's fate does
      // not shift the noise of the others.
      const double gauss = rng.normal();
      const bool drop_if_edge = rng.chance(noise->edge_drop_probability);
      if (z < noise->min_range || z > noise->max_range) continue;
      const double jump = noise->edge_jump + noise->edge_jump_per_metre * z;
      bool edge = false;
      const int du[4] = {1, -1, 0, 0}, dv[4] = {0, 0, 1, -1};
      for (int k = 0; k < 4 && !edge; ++k) {
        const int a = u + du[k], b = v + dv[k];
        if (a < 0 || b < 0 || a >= depth.cols || b >= depth.rows) continue;
        const double q = depth.ptr<float>(b)[a];
        edge = q <= 0 || std::abs(q - z) > jump;
      }
      if (edge && drop_if_edge) continue;
      o[u] = to_mm(z + noise->sigma(z) * gauss);
    }
  }
  return out;
}

}  // namespace pvdb::sim
