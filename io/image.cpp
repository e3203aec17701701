#include "io/image.h"

#include <spng.h>
#include <turbojpeg.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <vector>

#include "io/error.h"

namespace pvdb {

namespace {
// Largest image decoded (8192 x 8192): a corrupt header cannot make us allocate gigabytes.
constexpr std::uint64_t kMaxPixels = 1ull << 26;

enum class Want { kDepth16, kLabel, kColorRgb };

// Largest encoded file read (1 GiB): a device or pipe that never ends cannot exhaust memory.
constexpr std::size_t kMaxFileBytes = std::size_t{1} << 30;

// A regular file is read in one piece of its size; anything else that opens (a pipe, a device)
// is read to its end, so a FIFO blocks until its writer closes instead of failing.
std::vector<unsigned char> read_bytes(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (status.type() == std::filesystem::file_type::not_found)
    throw MissingInputError(path, "file is missing");
  if (ec) throw InputError(path, "cannot open file (" + ec.message() + ")");
  if (std::filesystem::is_directory(status))
    throw InputError(path, "cannot open file (a directory)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open file");
  std::vector<unsigned char> bytes;
  if (std::filesystem::is_regular_file(status)) {
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (ec) throw InputError(path, "cannot open file (" + ec.message() + ")");
    if (size > kMaxFileBytes) throw InputError(path, "cannot decode image (over 1 GiB)");
    bytes.resize(size);
    if (!in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size)))
      throw InputError(path, "read error");
  } else {
    char chunk[1 << 16];
    while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
      bytes.insert(bytes.end(), chunk, chunk + in.gcount());
      if (bytes.size() > kMaxFileBytes) throw InputError(path, "cannot decode image (over 1 GiB)");
    }
    if (in.bad()) throw InputError(path, "read error");
  }
  if (bytes.empty()) throw InputError(path, "cannot decode image (empty file)");
  return bytes;
}

void check_size(const std::string& path, std::uint64_t width, std::uint64_t height) {
  if (width == 0 || height == 0 || width * height > kMaxPixels)
    throw InputError(path, "cannot decode image (" + std::to_string(width) + "x" +
                               std::to_string(height) + " pixels, limit " +
                               std::to_string(kMaxPixels) + ")");
}

// libspng reports every failure through its return code; libpng (OpenCV's decoder) prints its
// own "libpng error" line first.
cv::Mat decode_png(const std::string& path, const std::vector<unsigned char>& bytes, Want want) {
  std::unique_ptr<spng_ctx, decltype(&spng_ctx_free)> ctx(spng_ctx_new(0), spng_ctx_free);
  if (!ctx) throw InputError(path, "cannot decode image (out of memory)");
  auto fail = [&](int code) {
    return InputError(path, std::string("cannot decode image (PNG: ") + spng_strerror(code) + ")");
  };
  // Ancillary chunks (text, ICC profiles) are bounded too; the image data is checked below.
  spng_set_chunk_limits(ctx.get(), 1 << 24, 1 << 26);
  if (int e = spng_set_png_buffer(ctx.get(), bytes.data(), bytes.size())) throw fail(e);
  spng_ihdr ihdr{};
  if (int e = spng_get_ihdr(ctx.get(), &ihdr)) throw fail(e);
  check_size(path, ihdr.width, ihdr.height);
  const bool gray = ihdr.color_type == SPNG_COLOR_TYPE_GRAYSCALE;
  int format = 0, type = 0;
  switch (want) {
    case Want::kDepth16:
      if (!gray || ihdr.bit_depth != 16)
        throw InputError(path, "depth must be a single-channel 16-bit PNG in millimetres");
      format = SPNG_FMT_PNG, type = CV_16UC1;  // host-endian samples
      break;
    case Want::kLabel:
      if (gray && ihdr.bit_depth == 16) {
        format = SPNG_FMT_PNG, type = CV_16UC1;
      } else if (gray) {
        format = SPNG_FMT_G8, type = CV_8UC1;
      } else if ((ihdr.color_type == SPNG_COLOR_TYPE_TRUECOLOR && ihdr.bit_depth == 8) ||
                 ihdr.color_type == SPNG_COLOR_TYPE_INDEXED) {
        format = SPNG_FMT_RGB8, type = CV_8UC3;
      } else {
        throw InputError(path, "label image must be 8/16-bit single-channel or 8-bit RGB");
      }
      break;
    case Want::kColorRgb:
      format = SPNG_FMT_RGB8, type = CV_8UC3;
      break;
  }
  cv::Mat image(static_cast<int>(ihdr.height), static_cast<int>(ihdr.width), type);
  std::size_t size = 0;
  if (int e = spng_decoded_image_size(ctx.get(), format, &size)) throw fail(e);
  if (size != image.total() * image.elemSize()) throw fail(SPNG_EINTERNAL);
  if (int e = spng_decode_image(ctx.get(), image.data, size, format, 0)) throw fail(e);
  return image;
}

// TurboJPEG keeps libjpeg's warnings (a truncated file) in its handle instead of printing them;
// a warning fails the decode, as a frame with grey rows would corrupt the map.
cv::Mat decode_jpeg(const std::string& path, const std::vector<unsigned char>& bytes, Want want) {
  if (want == Want::kDepth16)
    throw InputError(path, "depth must be a single-channel 16-bit PNG in millimetres");
  if (want == Want::kLabel) throw InputError(path, "label images must be PNG, not JPEG");
  std::unique_ptr<void, decltype(&tjDestroy)> tj(tjInitDecompress(), tjDestroy);
  if (!tj) throw InputError(path, "cannot decode image (out of memory)");
  auto fail = [&] {
    return InputError(path,
                      std::string("cannot decode image (JPEG: ") + tjGetErrorStr2(tj.get()) + ")");
  };
  int width = 0, height = 0, subsampling = 0, colorspace = 0;
  if (tjDecompressHeader3(tj.get(), bytes.data(), bytes.size(), &width, &height, &subsampling,
                          &colorspace) != 0)
    throw fail();
  check_size(path, static_cast<std::uint64_t>(width), static_cast<std::uint64_t>(height));
  cv::Mat rgb(height, width, CV_8UC3);
  if (tjDecompress2(tj.get(), bytes.data(), bytes.size(), rgb.data, width, 0, height, TJPF_RGB,
                    TJFLAG_STOPONWARNING) != 0)
    throw fail();
  return rgb;
}

bool is_png(const std::vector<unsigned char>& bytes) {
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  return bytes.size() >= 8 && std::equal(kPng, kPng + 8, bytes.begin());
}
bool is_jpeg(const std::vector<unsigned char>& bytes) {
  return bytes.size() >= 3 && bytes[0] == 0xff && bytes[1] == 0xd8 && bytes[2] == 0xff;
}

cv::Mat decode(const std::string& path, Want want) {
  const std::vector<unsigned char> bytes = read_bytes(path);
  if (is_png(bytes)) return decode_png(path, bytes, want);
  if (is_jpeg(bytes)) return decode_jpeg(path, bytes, want);
  throw InputError(path, "cannot decode image (neither PNG nor JPEG)");
}
}  // namespace

std::optional<cv::Size> image_size(const std::string& path) {
  // A pipe would block here and lose to this peek the bytes its reader needs.
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return std::nullopt;
  std::vector<unsigned char> bytes;
  try {
    bytes = read_bytes(path);
  } catch (const InputError&) {
    return std::nullopt;
  }
  if (is_png(bytes)) {
    std::unique_ptr<spng_ctx, decltype(&spng_ctx_free)> ctx(spng_ctx_new(0), spng_ctx_free);
    spng_ihdr ihdr{};
    if (ctx && spng_set_png_buffer(ctx.get(), bytes.data(), bytes.size()) == 0 &&
        spng_get_ihdr(ctx.get(), &ihdr) == 0)
      return cv::Size(static_cast<int>(ihdr.width), static_cast<int>(ihdr.height));
  } else if (is_jpeg(bytes)) {
    std::unique_ptr<void, decltype(&tjDestroy)> tj(tjInitDecompress(), tjDestroy);
    int width = 0, height = 0, subsampling = 0, colorspace = 0;
    if (tj && tjDecompressHeader3(tj.get(), bytes.data(), bytes.size(), &width, &height,
                                  &subsampling, &colorspace) == 0)
      return cv::Size(width, height);
  }
  return std::nullopt;
}

cv::Mat read_depth(const std::string& path, double units_per_metre, int expected_width,
                   int expected_height) {
  const cv::Mat raw = decode(path, Want::kDepth16);
  if ((expected_width > 0 && raw.cols != expected_width) ||
      (expected_height > 0 && raw.rows != expected_height)) {
    throw InputError(path, "depth is " + std::to_string(raw.cols) + "x" + std::to_string(raw.rows) +
                               ", expected " + std::to_string(expected_width) + "x" +
                               std::to_string(expected_height));
  }
  return depth_to_metres(raw, units_per_metre);
}

cv::Mat depth_to_metres(const cv::Mat& raw, double units_per_metre) {
  // Every 16-bit value's metres, as the division gives them, in a table built once per scale and
  // thread (65,536 divisions): a frame then costs a load a pixel instead of a division.
  thread_local std::vector<float> table;
  thread_local double table_units = 0;
  if (table.empty() || !(table_units == units_per_metre)) {
    table.resize(65536);
    for (int d = 0; d < 65536; ++d)
      table[d] = (d == 0 || d == 65535) ? 0.0f : static_cast<float>(d / units_per_metre);
    table_units = units_per_metre;
  }
  cv::Mat metres(raw.rows, raw.cols, CV_32F);
  for (int v = 0; v < raw.rows; ++v) {
    const std::uint16_t* in = raw.ptr<std::uint16_t>(v);
    float* out = metres.ptr<float>(v);
    for (int u = 0; u < raw.cols; ++u) out[u] = table[in[u]];
  }
  return metres;
}

cv::Mat read_color_rgb(const std::string& path) { return decode(path, Want::kColorRgb); }

cv::Mat read_label_image(const std::string& path) { return decode(path, Want::kLabel); }

std::vector<unsigned char> encode_png(const cv::Mat& image, int compression) {
  const int type = image.type();
  if (image.empty() || (type != CV_8UC1 && type != CV_16UC1 && type != CV_8UC3))
    throw std::invalid_argument(
        "encode_png: a non-empty 8/16-bit single-channel or 8-bit RGB image");
  const cv::Mat pixels = image.isContinuous() ? image : image.clone();
  std::unique_ptr<spng_ctx, decltype(&spng_ctx_free)> ctx(spng_ctx_new(SPNG_CTX_ENCODER),
                                                          spng_ctx_free);
  if (!ctx) throw std::runtime_error("PNG encoder: out of memory");
  auto check = [](int code) {
    if (code) throw std::runtime_error(std::string("PNG encoder: ") + spng_strerror(code));
  };
  check(spng_set_option(ctx.get(), SPNG_ENCODE_TO_BUFFER, 1));
  check(spng_set_option(ctx.get(), SPNG_IMG_COMPRESSION_LEVEL, compression));
  spng_ihdr ihdr{};
  ihdr.width = static_cast<std::uint32_t>(pixels.cols);
  ihdr.height = static_cast<std::uint32_t>(pixels.rows);
  ihdr.bit_depth = type == CV_16UC1 ? 16 : 8;
  ihdr.color_type = type == CV_8UC3 ? SPNG_COLOR_TYPE_TRUECOLOR : SPNG_COLOR_TYPE_GRAYSCALE;
  check(spng_set_ihdr(ctx.get(), &ihdr));
  // SPNG_FMT_PNG: the IHDR's format, 16-bit samples in host byte order (as decode_png reads them).
  check(spng_encode_image(ctx.get(), pixels.data, pixels.total() * pixels.elemSize(), SPNG_FMT_PNG,
                          SPNG_ENCODE_FINALIZE));
  std::size_t size = 0;
  int error = 0;
  std::unique_ptr<void, decltype(&std::free)> buffer(spng_get_png_buffer(ctx.get(), &size, &error),
                                                     std::free);
  check(error);
  if (!buffer) throw std::runtime_error("PNG encoder: no output");
  const auto* begin = static_cast<const unsigned char*>(buffer.get());
  return std::vector<unsigned char>(begin, begin + size);
}

std::vector<unsigned char> encode_jpeg(const cv::Mat& rgb, int quality) {
  if (rgb.empty() || rgb.type() != CV_8UC3)
    throw std::invalid_argument("encode_jpeg: a non-empty 8-bit RGB image");
  if (quality < 1 || quality > 100) throw std::invalid_argument("encode_jpeg: quality in 1-100");
  const cv::Mat pixels = rgb.isContinuous() ? rgb : rgb.clone();
  std::unique_ptr<void, decltype(&tjDestroy)> tj(tjInitCompress(), tjDestroy);
  if (!tj) throw std::runtime_error("JPEG encoder: out of memory");
  unsigned char* out = nullptr;
  unsigned long size = 0;
  const int status = tjCompress2(tj.get(), pixels.data, pixels.cols, 0, pixels.rows, TJPF_RGB, &out,
                                 &size, TJSAMP_420, quality, 0);
  std::unique_ptr<unsigned char, decltype(&tjFree)> owned(out, tjFree);
  if (status != 0)
    throw std::runtime_error(std::string("JPEG encoder: ") + tjGetErrorStr2(tj.get()));
  return std::vector<unsigned char>(out, out + size);
}

}  // namespace pvdb
