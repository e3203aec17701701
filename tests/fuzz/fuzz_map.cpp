// Fuzzes the .vdb map reader (the check of grids/vdb_guard, OpenVDB's parsing of what passes it,
// then the map's grids and metadata checks).
#include "grids/map_file.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = pvdb::fuzz::write_scratch("map.vdb", data, size);
  pvdb::fuzz::returns_or_input_error([&] { pvdb::load_map(path); });
  return 0;
}
