#pragma once
// Image decoding with checked sizes and types (every failure is an InputError naming the file),
// and encoding to PNG and JPEG bytes. libspng and TurboJPEG, not OpenCV's imgcodecs: through GDAL
// that library pulls 111 more shared libraries into every process, 0.2 s of dynamic linking a
// start.
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace pvdb {

// Width x height from a PNG or JPEG header, nothing decoded; nullopt when the file is missing, not
// a regular file (a pipe is left unread) or its header unreadable.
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

// PNG bytes of a CV_8UC1, CV_16UC1 or CV_8UC3 (RGB order) image, zlib level `compression` (0-9);
// decoding them gives the same pixels back. Throws std::invalid_argument for another type or an
// empty image, std::runtime_error when the encoder fails.
std::vector<unsigned char> encode_png(const cv::Mat& image, int compression = 3);
// JPEG bytes (4:2:0 chroma, `quality` 1-100) of a CV_8UC3 RGB image; throws as encode_png.
std::vector<unsigned char> encode_jpeg(const cv::Mat& rgb, int quality);

}  // namespace pvdb
