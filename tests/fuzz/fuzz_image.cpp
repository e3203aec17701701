// Fuzzes the depth, colour and label image decoders (PNG, JPEG or any format OpenCV detects).
#include "io/image.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = pvdb::fuzz::write_scratch("image", data, size).string();
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_depth(path, 1000); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_depth(path, 1000, 4, 3); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_color_rgb(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_label_image(path); });
  return 0;
}
