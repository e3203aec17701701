#pragma once
// Image decoding with checked sizes and types; every failure is an InputError naming the file.
#include <opencv2/core.hpp>
#include <optional>
#include <string>

namespace pvdb {

// Width x height from a PNG or JPEG header, nothing decoded; nullopt when the file is missing or
// its header unreadable.
std::optional<cv::Size> image_size(const std::string& path);

// uint16 depth PNG -> CV_32F metres (value / units_per_metre: 1000 for millimetres); 0 and
// 65535 (7-Scenes' invalid) become 0.
cv::Mat read_depth(const std::string& path, double units_per_metre, int expected_width = 0,
                   int expected_height = 0);
// The same conversion of a CV_16U image already in memory.
cv::Mat depth_to_metres(const cv::Mat& raw, double units_per_metre);

// 8-bit colour image -> CV_8UC3 in RGB order.
cv::Mat read_color_rgb(const std::string& path);

// A label image read unchanged (8/16-bit single channel or 8-bit 3-channel RGB order).
cv::Mat read_label_image(const std::string& path);

}  // namespace pvdb
