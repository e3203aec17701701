// Fuzzes the COCO panoptic segmentation reader. Input: segments JSON, kPartSeparator, PNG.
#include "io/segmentation_reader.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto parts = pvdb::fuzz::split_parts(data, size, 2);
  pvdb::fuzz::write_scratch("panoptic/0.json", parts[0]);
  pvdb::fuzz::write_scratch("panoptic/0.png", parts[1]);
  const auto reader = pvdb::make_panoptic_reader(pvdb::fuzz::scratch_dir() / "panoptic",
                                                 pvdb::CategorySet::scannet20());
  // Depth grid 4x3; labels of another size are resampled through the colour intrinsics.
  const pvdb::Intrinsics depth_k{2.0, 2.0, 1.5, 1.0, 4, 3};
  const pvdb::Intrinsics label_k{4.0, 4.0, 3.5, 2.5, 8, 6};
  pvdb::fuzz::returns_or_input_error([&] { reader->read(0, depth_k, label_k); });
  pvdb::fuzz::returns_or_input_error([&] { reader->read(0, depth_k, pvdb::Intrinsics{}); });
  return 0;
}
