// Frame preprocessing on hand-made images: the depth range clip with its pixel counts, and
// nearest-neighbour resampling onto a decimated grid.
#include <tbb/global_control.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "engine/preprocess.h"

using namespace pvdb;

TEST_CASE("clip_depth zeroes invalid and out-of-range depth", "[preprocess]") {
  // 40 rows of [0, 0.05, 0.1, 2, 5, 5.01, NaN, -1]: in [0.1, 5] are 0.1, 2 and 5.
  const float row[] = {
      0.0f, 0.05f, 0.1f, 2.0f, 5.0f, 5.01f, std::numeric_limits<float>::quiet_NaN(), -1.0f};
  cv::Mat depth(40, 8, CV_32F);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < 8; ++u) depth.at<float>(v, u) = row[u];
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    cv::Mat out;
    CHECK(clip_depth(depth, 0.1, 5.0, out).valid == 3 * 40);
    CHECK(cv::countNonZero(out) == 3 * 40);
    const float expected[] = {0, 0, 0.1f, 2.0f, 5.0f, 0, 0, 0};
    for (int v = 0; v < out.rows; ++v)
      for (int u = 0; u < 8; ++u) CHECK(out.at<float>(v, u) == expected[u]);
    // The buffer is reused when the size matches; a zero minimum keeps 0 invalid.
    const float* buffer = out.ptr<float>();
    CHECK(clip_depth(depth, 0.0, 10.0, out).valid == 5 * 40);  // 0.05, 0.1, 2, 5, 5.01
    CHECK(cv::countNonZero(out) == 5 * 40);
    CHECK(out.ptr<float>() == buffer);
  }
}

TEST_CASE("clip_depth counts each segment's valid pixels, pixel by pixel", "[preprocess]") {
  // Random depths (a third out of range or invalid) and segment ids in [-1, 6): ids 0..4 are the
  // frame's segments, 5 is out of range; counted here one pixel at a time.
  cv::Mat depth(53, 71, CV_32F), segments(53, 71, CV_32S);
  cv::RNG rng(5);
  rng.fill(depth, cv::RNG::UNIFORM, -1.0, 8.0);
  for (int v = 0; v < segments.rows; ++v)
    for (int u = 0; u < segments.cols; ++u)
      // Runs of a few pixels, as a segmentation has, with single-pixel changes between them.
      segments.at<int>(v, u) = (u / (1 + v % 4) + v) % 7 - 1;
  std::vector<int> expected(5, 0);
  std::size_t valid = 0;
  bool out_of_range = false;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const float d = depth.at<float>(v, u);
      const int s = segments.at<int>(v, u);
      const bool ok = d >= 0.5f && d <= 6.0f;
      valid += ok;
      if (s >= 0 && s < 5 && ok) ++expected[s];
      out_of_range |= s == 5;
    }
  REQUIRE(out_of_range);
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    cv::Mat out;
    const PixelCounts counts = clip_depth(depth, 0.5, 6.0, out, &segments, 5);
    CHECK(counts.valid == valid);
    CHECK(counts.segment == expected);
    CHECK(counts.out_of_range);
    // With the out-of-range id made void the flag clears and no count moves.
    cv::Mat cleaned = segments.clone();
    cleaned.setTo(-1, segments == 5);
    const PixelCounts clean = clip_depth(depth, 0.5, 6.0, out, &cleaned, 5);
    CHECK_FALSE(clean.out_of_range);
    CHECK(clean.segment == expected);
    CHECK(clip_depth(depth, 0.5, 6.0, out).segment.empty());
  }
}

TEST_CASE("resample_nearest picks the source pixel under each output centre", "[preprocess]") {
  cv::Mat image(4, 6, CV_32S);
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 6; ++u) image.at<int>(v, u) = 10 * v + u;
  Intrinsics full;
  full.width = 6, full.height = 4, full.fx = full.fy = 6, full.cx = 2.5, full.cy = 1.5;
  const Intrinsics half = full.scaled(0.5);  // 3 x 2
  const cv::Mat out = resample_nearest(image, full, half);
  REQUIRE(out.cols == half.width);
  REQUIRE(out.rows == half.height);
  // Pixel centres scale about the image corner: cx' = (2.5 + 0.5) / 2 - 0.5 = 1, cy' = 0.5, so
  // output u maps to (u - 1) / 3 * 6 + 2.5 = 2u + 0.5 in the source: 0.5, 2.5, 4.5, rounded half
  // away from zero to 1, 3, 5; rows 0.5, 2.5 to 1, 3.
  CHECK(half.cx == 1.0);
  CHECK(half.cy == 0.5);
  const int expected[2][3] = {{11, 13, 15}, {31, 33, 35}};
  for (int v = 0; v < 2; ++v)
    for (int u = 0; u < 3; ++u) CHECK(out.at<int>(v, u) == expected[v][u]);
  CHECK(resample_nearest(image, full, full).data == image.data);  // same size: no copy
}
