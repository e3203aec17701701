// Fuzzes the PLY reader (ascii and binary), both as raw columns and as a Mesh.
#include "io/ply.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = pvdb::fuzz::write_scratch("mesh.ply", data, size);
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_ply_data(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_ply(path); });
  return 0;
}
