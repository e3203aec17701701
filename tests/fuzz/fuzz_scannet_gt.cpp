// Fuzzes the ScanNet 3D ground-truth reader. Input: mesh PLY, kPartSeparator, segs JSON,
// kPartSeparator, aggregation JSON (the PLY reader has its own target; this one aims at the JSON).
#include "io/scannet_gt.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto parts = pvdb::fuzz::split_parts(data, size, 3);
  pvdb::fuzz::write_scratch("gt/scene0000_00_vh_clean_2.ply", parts[0]);
  pvdb::fuzz::write_scratch("gt/scene0000_00_vh_clean_2.0.010000.segs.json", parts[1]);
  pvdb::fuzz::write_scratch("gt/scene0000_00.aggregation.json", parts[2]);
  const pvdb::LabelTable table(pvdb::LabelTableVersion::kV2, {{1, 1}, {2, 5}, {3, 2}},
                               {{"wall", 1}, {"chair", 5}, {"floor", 2}});
  pvdb::fuzz::returns_or_input_error(
      [&] { pvdb::read_scannet_gt(pvdb::fuzz::scratch_dir() / "gt", "scene0000_00", table); });
  return 0;
}
