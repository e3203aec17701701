// Fuzzes the text readers of poses and intrinsics matrices.
#include "io/camera.h"
#include "io/pose.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = pvdb::fuzz::write_scratch("matrix.txt", data, size).string();
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_pose(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_intrinsics_matrix(path); });
  return 0;
}
