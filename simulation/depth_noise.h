#pragma once
// A Kinect-like depth sensor model applied to rendered depth: axial Gaussian noise with
// sigma(z) = sigma0 + sigma2 (z - z0)^2, pixels dropped at depth discontinuities, a valid range,
// and millimetre quantisation into the uint16 depth images of the ScanNet layout. Every random
// draw comes from the Rng passed in, so its state fixes the output bytes.
#include <opencv2/core.hpp>

#include "simulation/random.h"

namespace pvdb::sim {

struct DepthNoise {
  double sigma0 = 0.0012, sigma2 = 0.0019, z0 = 0.4;  // metres
  double min_range = 0.4, max_range = 6.0;            // outside: 0 (invalid)
  // A pixel is at a discontinuity when a 4-neighbour has no surface or differs in depth by more
  // than edge_jump + edge_jump_per_metre * z; such pixels are dropped with this probability.
  double edge_jump = 0.05, edge_jump_per_metre = 0.02, edge_drop_probability = 0.8;

  double sigma(double z) const { return sigma0 + sigma2 * (z - z0) * (z - z0); }
};

// Rendered CV_32F metres (0 = no surface) -> CV_16U millimetres (0 = invalid). Without a noise
// model (nullptr) the depth is only rounded to millimetres (values above 65.534 m become 0).
cv::Mat sense_depth(const cv::Mat& depth, const DepthNoise* noise, Rng& rng);

}  // namespace pvdb::sim
