// Fuzzes the ScanNet 2D ground-truth reader and the label table reader.
// Input: label table TSV, kPartSeparator, label-filt PNG, kPartSeparator, instance-filt PNG.
#include "io/label_table.h"
#include "io/segmentation_reader.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto parts = pvdb::fuzz::split_parts(data, size, 3);
  const auto table_path = pvdb::fuzz::write_scratch("labels.tsv", parts[0]);
  pvdb::fuzz::write_scratch("scan/label-filt/0.png", parts[1]);
  pvdb::fuzz::write_scratch("scan/instance-filt/0.png", parts[2]);
  // A table the images can still be read with when the fuzzed one is rejected.
  pvdb::LabelTable table(pvdb::LabelTableVersion::kV2, {{1, 1}, {2, 5}, {3, 2}},
                         {{"wall", 1}, {"chair", 5}, {"floor", 2}});
  pvdb::fuzz::returns_or_input_error([&] { table = pvdb::read_label_table(table_path); });
  const auto reader = pvdb::make_scannet_gt_reader(pvdb::fuzz::scratch_dir() / "scan", table,
                                                   pvdb::CategorySet::scannet20());
  const pvdb::Intrinsics depth_k{2.0, 2.0, 1.5, 1.0, 4, 3};
  const pvdb::Intrinsics label_k{4.0, 4.0, 3.5, 2.5, 8, 6};
  pvdb::fuzz::returns_or_input_error([&] { reader->read(0, depth_k, label_k); });
  return 0;
}
