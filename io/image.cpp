#include "io/image.h"

#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/error.h"

namespace pvdb {

namespace {
cv::Mat decode(const std::string& path, int flags) {
  if (!std::filesystem::exists(path)) throw InputError(path, "file is missing");
  cv::Mat image;
  try {
    image = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    throw InputError(path, "cannot decode image (" + std::string(e.what()).substr(0, 80) + ")");
  }
  if (image.empty()) throw InputError(path, "cannot decode image (truncated or not an image)");
  return image;
}
}  // namespace

cv::Mat read_depth_mm(const std::string& path, int expected_width, int expected_height) {
  cv::Mat raw = decode(path, cv::IMREAD_UNCHANGED);
  if (raw.type() != CV_16UC1) {
    throw InputError(path, "depth must be a single-channel 16-bit PNG in millimetres");
  }
  if ((expected_width > 0 && raw.cols != expected_width) ||
      (expected_height > 0 && raw.rows != expected_height)) {
    throw InputError(path, "depth is " + std::to_string(raw.cols) + "x" + std::to_string(raw.rows) +
                               ", expected " + std::to_string(expected_width) + "x" +
                               std::to_string(expected_height));
  }
  cv::Mat metres(raw.rows, raw.cols, CV_32F);
  for (int v = 0; v < raw.rows; ++v) {
    const std::uint16_t* in = raw.ptr<std::uint16_t>(v);
    float* out = metres.ptr<float>(v);
    for (int u = 0; u < raw.cols; ++u) {
      out[u] = (in[u] == 0 || in[u] == 65535) ? 0.0f : in[u] * 0.001f;
    }
  }
  return metres;
}

cv::Mat read_color_rgb(const std::string& path) {
  cv::Mat bgr = decode(path, cv::IMREAD_COLOR);
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

cv::Mat read_label_image(const std::string& path) {
  cv::Mat raw = decode(path, cv::IMREAD_UNCHANGED);
  if (raw.channels() == 3 && raw.depth() == CV_8U) {
    cv::Mat rgb;
    cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
    return rgb;
  }
  if (raw.channels() == 1 && (raw.depth() == CV_8U || raw.depth() == CV_16U)) return raw;
  throw InputError(path, "label image must be 8/16-bit single-channel or 8-bit RGB");
}

}  // namespace pvdb
