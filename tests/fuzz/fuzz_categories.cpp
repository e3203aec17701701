// Fuzzes the COCO-panoptic categories JSON reader.
#include "io/categories.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = pvdb::fuzz::write_scratch("categories.json", data, size).string();
  pvdb::fuzz::returns_or_input_error([&] { pvdb::CategorySet::read_json(path); });
  return 0;
}
