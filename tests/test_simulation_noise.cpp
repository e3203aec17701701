// The depth sensor model: noise statistics against the model's sigma, quantisation, range
// limits and drop-outs at depth discontinuities.
#include <catch2/catch.hpp>
#include <cmath>

#include "simulation/depth_noise.h"

using namespace pvdb::sim;

TEST_CASE("axial noise at a known depth has the model's standard deviation", "[noise]") {
  const DepthNoise model;
  for (double z : {1.0, 2.0, 3.5}) {
    const cv::Mat depth(200, 200, CV_32F, cv::Scalar(z));
    Rng rng(7);
    const cv::Mat mm = sense_depth(depth, &model, rng);
    double sum = 0, sum2 = 0;
    int n = 0;
    for (int v = 1; v < 199; ++v) {
      for (int u = 1; u < 199; ++u) {
        const double e = mm.at<std::uint16_t>(v, u) * 0.001 - z;
        sum += e, sum2 += e * e, ++n;
      }
    }
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
    INFO("z = " << z << " sd = " << sd << " model = " << model.sigma(z));
    CHECK(sd == Approx(model.sigma(z)).epsilon(0.2));
    CHECK(std::abs(mean) < 3 * model.sigma(z) / std::sqrt(n) + 0.0005);
  }
}

TEST_CASE("without noise depth is rounded to millimetres, with it range limits apply", "[noise]") {
  cv::Mat depth(4, 4, CV_32F, cv::Scalar(2.0004));
  depth.at<float>(0, 0) = 0;
  depth.at<float>(3, 3) = 70.0f;
  Rng rng(1);
  const cv::Mat exact = sense_depth(depth, nullptr, rng);
  CHECK(exact.at<std::uint16_t>(1, 1) == 2000);
  CHECK(exact.at<std::uint16_t>(0, 0) == 0);
  CHECK(exact.at<std::uint16_t>(3, 3) == 0);  // beyond uint16 millimetres
  const DepthNoise model;
  const cv::Mat near(8, 8, CV_32F, cv::Scalar(0.3)), far(8, 8, CV_32F, cv::Scalar(6.5));
  CHECK(cv::countNonZero(sense_depth(near, &model, rng)) == 0);
  CHECK(cv::countNonZero(sense_depth(far, &model, rng)) == 0);
}

TEST_CASE("pixels at a depth discontinuity drop out at the model's rate, others never", "[noise]") {
  cv::Mat depth(100, 100, CV_32F, cv::Scalar(1.0));
  depth(cv::Rect(50, 0, 50, 100)).setTo(3.0);
  const DepthNoise model;
  Rng rng(3);
  const cv::Mat mm = sense_depth(depth, &model, rng);
  int edge_dropped = 0, inner_dropped = 0;
  for (int v = 0; v < 100; ++v) {
    for (int u = 0; u < 100; ++u) {
      const bool dropped = mm.at<std::uint16_t>(v, u) == 0;
      if (u == 49 || u == 50) {
        edge_dropped += dropped;
      } else {
        inner_dropped += dropped;
      }
    }
  }
  CHECK(edge_dropped / 200.0 == Approx(model.edge_drop_probability).margin(0.1));
  CHECK(inner_dropped == 0);
}
