// Image decoders (libspng for PNG, TurboJPEG for JPEG): the same pixels OpenCV's imread gives for
// every kind of image the readers take, and one InputError naming the file for each bad one,
// with nothing printed by the decoders themselves. The encoders: OpenCV's imread reads back
// exactly the PNG pixels written, and the JPEG pixels within compression error.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "fixtures.h"
#include "input_error.h"
#include "io/image.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

cv::Mat random_image(int rows, int cols, int type, int seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, type == CV_16UC1 ? 65536 : 256);
  return m;
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

cv::Mat imread_rgb(const fs::path& path) {
  cv::Mat bgr = cv::imread(path.string(), cv::IMREAD_COLOR), rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

std::string bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace

TEST_CASE("PNG and JPEG decode to OpenCV's pixels", "[io][image]") {
  const fs::path dir = fresh_dir("image_decode");
  SECTION("16-bit depth PNG: millimetres to metres, 0 and 65535 invalid") {
    cv::Mat mm = random_image(37, 53, CV_16UC1, 1);
    mm.at<std::uint16_t>(0, 0) = 0;
    mm.at<std::uint16_t>(0, 1) = 65535;
    mm.at<std::uint16_t>(0, 2) = 1234;
    const fs::path png = dir / "depth.png";
    REQUIRE(cv::imwrite(png.string(), mm));
    const cv::Mat metres = read_depth(png.string(), 1000, 53, 37);
    REQUIRE(metres.type() == CV_32F);
    CHECK(metres.at<float>(0, 0) == 0.0f);
    CHECK(metres.at<float>(0, 1) == 0.0f);
    CHECK(metres.at<float>(0, 2) == 1.234f);
    // Every pixel equals the division rounded to float, in millimetres and in TUM's units (5000
    // per metre).
    for (const double units : {1000.0, 5000.0}) {
      const cv::Mat scaled = read_depth(png.string(), units, 53, 37);
      int differing = 0;
      for (int v = 0; v < mm.rows; ++v)
        for (int u = 0; u < mm.cols; ++u) {
          const std::uint16_t d = mm.at<std::uint16_t>(v, u);
          const float expected = (d == 0 || d == 65535) ? 0.0f : static_cast<float>(d / units);
          differing += scaled.at<float>(v, u) != expected;
        }
      CHECK(differing == 0);
    }
  }
  SECTION("colour JPEG and PNG in RGB order") {
    const cv::Mat bgr = random_image(48, 64, CV_8UC3, 2);
    cv::Mat smooth;
    cv::GaussianBlur(bgr, smooth, cv::Size(7, 7), 2.0);
    for (const char* name : {"color.jpg", "color.png"}) {
      INFO(name);
      const fs::path file = dir / name;
      REQUIRE(cv::imwrite(file.string(), smooth));
      CHECK(same(read_color_rgb(file.string()), imread_rgb(file)));
    }
    const fs::path gray = dir / "gray.jpg";
    REQUIRE(cv::imwrite(gray.string(), random_image(16, 24, CV_8UC1, 3)));
    CHECK(same(read_color_rgb(gray.string()), imread_rgb(gray)));
  }
  SECTION("label images: RGB, 8-bit and 16-bit single channel, unchanged") {
    const cv::Mat rgb = random_image(20, 30, CV_8UC3, 4);
    const fs::path p_rgb = dir / "panoptic.png";
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    REQUIRE(cv::imwrite(p_rgb.string(), bgr));
    CHECK(same(read_label_image(p_rgb.string()), rgb));
    for (int type : {CV_8UC1, CV_16UC1}) {
      const cv::Mat labels = random_image(20, 30, type, 5 + type);
      const fs::path p = dir / "labels.png";
      REQUIRE(cv::imwrite(p.string(), labels));
      CHECK(same(read_label_image(p.string()), labels));
    }
  }
}

TEST_CASE("depth_to_metres gives every 16-bit value's quotient, whatever scale came before",
          "[io][image]") {
  // All 65,536 values in one image, converted at scales in turn (the conversion keeps a table per
  // scale and thread): each pixel must be the value divided by the scale, 0 and 65535 give 0.
  cv::Mat raw(256, 256, CV_16U);
  for (int d = 0; d < 65536; ++d)
    raw.at<std::uint16_t>(d / 256, d % 256) = static_cast<std::uint16_t>(d);
  for (const double scale : {1000.0, 5000.0, 4000.5, 1000.0}) {
    const cv::Mat metres = depth_to_metres(raw, scale);
    REQUIRE(metres.type() == CV_32F);
    int wrong = 0;
    for (int d = 0; d < 65536; ++d) {
      const float expected = d == 0 || d == 65535 ? 0.0f : static_cast<float>(d / scale);
      wrong += metres.at<float>(d / 256, d % 256) != expected;
    }
    CHECK(wrong == 0);
  }
  // Another thread builds its own table and agrees.
  cv::Mat other;
  std::thread([&] { other = depth_to_metres(raw, 5000.0); }).join();
  CHECK(cv::countNonZero(other != depth_to_metres(raw, 5000.0)) == 0);
}

TEST_CASE("PNG and JPEG encoders write what OpenCV reads back", "[io][image][encode]") {
  const fs::path dir = fresh_dir("image_encode");
  auto write = [&](const std::string& name, const std::vector<unsigned char>& bytes) {
    const fs::path path = dir / name;
    write_text(path, std::string(bytes.begin(), bytes.end()));
    return path;
  };
  SECTION("PNG: 16-bit, 8-bit and RGB pixels exactly, from a non-continuous view too") {
    cv::Mat depth = random_image(31, 47, CV_16UC1, 11);
    depth.at<std::uint16_t>(0, 0) = 65535;  // both bytes of a sample matter: byte order
    depth.at<std::uint16_t>(0, 1) = 258;
    const fs::path p16 = write("depth.png", encode_png(depth));
    CHECK(same(cv::imread(p16.string(), cv::IMREAD_UNCHANGED), depth));
    CHECK(same(read_label_image(p16.string()), depth));
    const cv::Mat gray = random_image(20, 30, CV_8UC1, 12);
    CHECK(same(cv::imread(write("gray.png", encode_png(gray, 9)).string(), cv::IMREAD_UNCHANGED),
               gray));
    const cv::Mat rgb = random_image(40, 50, CV_8UC3, 13);
    const cv::Mat view = rgb(cv::Rect(5, 3, 30, 20));  // rows 50 pixels apart: not continuous
    REQUIRE_FALSE(view.isContinuous());
    const fs::path prgb = write("rgb.png", encode_png(view, 0));
    CHECK(same(imread_rgb(prgb), view));
    CHECK(same(read_label_image(prgb.string()), view));
  }
  SECTION("JPEG: RGB order, within compression error, decoded alike by both decoders") {
    cv::Mat rgb(48, 64, CV_8UC3, cv::Scalar(200, 40, 10)), smooth;  // red in RGB order
    rgb(cv::Rect(32, 0, 32, 48)).setTo(cv::Scalar(10, 60, 220));    // blue right half
    cv::GaussianBlur(rgb, smooth, cv::Size(5, 5), 1.5);
    const fs::path jpg = write("color.jpg", encode_jpeg(smooth, 95));
    const cv::Mat back = imread_rgb(jpg);
    CHECK(same(read_color_rgb(jpg.string()), back));
    CHECK(cv::PSNR(back, smooth) > 35.0);
    CHECK(back.at<cv::Vec3b>(24, 8)[0] > 180);   // still red on the left ...
    CHECK(back.at<cv::Vec3b>(24, 56)[2] > 200);  // ... and blue on the right
    CHECK(encode_jpeg(smooth, 30).size() < encode_jpeg(smooth, 95).size());
  }
  SECTION("other types and arguments are refused") {
    CHECK_THROWS_AS(encode_png(cv::Mat(4, 4, CV_32F, cv::Scalar(0))), std::invalid_argument);
    CHECK_THROWS_AS(encode_png(cv::Mat()), std::invalid_argument);
    CHECK_THROWS_AS(encode_jpeg(cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)), 90), std::invalid_argument);
    CHECK_THROWS_AS(encode_jpeg(cv::Mat(4, 4, CV_8UC3, cv::Scalar(0)), 0), std::invalid_argument);
  }
}

TEST_CASE("an image written into a FIFO is read to its end and decoded", "[io][image]") {
  const fs::path dir = fresh_dir("image_fifo");
  const cv::Mat mm = random_image(21, 34, CV_16UC1, 11);
  const fs::path png = dir / "depth.png", fifo = dir / "fifo.png";
  REQUIRE(cv::imwrite(png.string(), mm));
  const std::string bytes = bytes_of(png);
  REQUIRE(::mkfifo(fifo.c_str(), 0644) == 0);
  // Sizing a sequence peeks at headers: a FIFO is left unread (opening it would block).
  CHECK(image_size(png.string()) == cv::Size(34, 21));
  CHECK_FALSE(image_size(fifo.string()).has_value());
  CHECK_FALSE(image_size((dir / "none.png").string()).has_value());
  // The writer hands the file over in two pieces; the reader must wait for the second.
  std::thread writer([&] {
    std::ofstream out(fifo, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
    out.flush();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    out.write(bytes.data() + bytes.size() / 2,
              static_cast<std::streamsize>(bytes.size() - bytes.size() / 2));
  });
  const cv::Mat from_fifo = read_depth(fifo.string(), 1000);
  writer.join();
  CHECK(same(from_fifo, read_depth(png.string(), 1000)));
}

TEST_CASE("bad images give one InputError naming the file", "[io][image][bad]") {
  const fs::path dir = fresh_dir("image_bad");
  const fs::path png = dir / "depth.png", jpg = dir / "color.jpg";
  REQUIRE(cv::imwrite(png.string(), random_image(30, 40, CV_16UC1, 7)));
  cv::Mat smooth;
  cv::GaussianBlur(random_image(60, 80, CV_8UC3, 8), smooth, cv::Size(5, 5), 1.5);
  REQUIRE(cv::imwrite(jpg.string(), smooth));
  const std::string png_bytes = bytes_of(png), jpg_bytes = bytes_of(jpg);

  const fs::path cut_png = dir / "cut.png", cut_jpg = dir / "cut.jpg";
  write_text(cut_png, png_bytes.substr(0, png_bytes.size() / 2));
  CHECK_THAT(error_of([&] { read_depth(cut_png.string(), 1000); }),
             Catch::StartsWith(cut_png.string() + ": cannot decode image (PNG: "));
  write_text(cut_jpg, jpg_bytes.substr(0, jpg_bytes.size() / 2));
  CHECK(error_of([&] { read_color_rgb(cut_jpg.string()); }) ==
        cut_jpg.string() + ": cannot decode image (JPEG: Premature end of JPEG file)");

  const fs::path text = dir / "notes.png", empty = dir / "empty.png", missing = dir / "none.png";
  write_text(text, "not an image at all\n");
  write_text(empty, "");
  CHECK(error_of([&] { read_label_image(text.string()); }) ==
        text.string() + ": cannot decode image (neither PNG nor JPEG)");
  CHECK(error_of([&] { read_depth(empty.string(), 1000); }) ==
        empty.string() + ": cannot decode image (empty file)");
  CHECK(error_of([&] { read_color_rgb(missing.string()); }) ==
        missing.string() + ": file is missing");
  CHECK(error_of([&] { read_depth(dir.string(), 1000); }) ==
        dir.string() + ": cannot open file (a directory)");

  CHECK(error_of([&] { read_depth(jpg.string(), 1000); }) ==
        jpg.string() + ": depth must be a single-channel 16-bit PNG in millimetres");
  CHECK(error_of([&] { read_label_image(jpg.string()); }) ==
        jpg.string() + ": label images must be PNG, not JPEG");
  const fs::path rgba = dir / "rgba.png";
  REQUIRE(cv::imwrite(rgba.string(), random_image(4, 4, CV_8UC4, 9)));
  CHECK(error_of([&] { read_label_image(rgba.string()); }) ==
        rgba.string() + ": label image must be 8/16-bit single-channel or 8-bit RGB");

  // A JPEG whose frame header claims 60000 x 60000 pixels: refused before any allocation.
  std::string huge = jpg_bytes;
  const std::size_t sof = huge.find("\xff\xc0");
  REQUIRE(sof != std::string::npos);
  for (std::size_t at : {sof + 5, sof + 7}) {  // height, then width, big-endian
    huge[at] = static_cast<char>(60000 >> 8);
    huge[at + 1] = static_cast<char>(60000 & 0xff);
  }
  const fs::path big = dir / "huge.jpg";
  write_text(big, huge);
  CHECK(error_of([&] { read_color_rgb(big.string()); }) ==
        big.string() + ": cannot decode image (60000x60000 pixels, limit 67108864)");
}
