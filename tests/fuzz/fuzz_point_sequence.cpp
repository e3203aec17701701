// Fuzzes the point-cloud sequence readers: a one-scan KITTI sequence (calib.txt, poses.txt,
// velodyne/000000.bin, labels/000000.label) and a one-scan points/ + pose/ sequence
// (points/0.ply, pose/0.txt, panoptic_categories.json), each opened and loaded with labels, and
// the KITTI one and its copy as a two-sensor rig merged by a times.txt (the label bytes' part).
#include <filesystem>

#include "io/point_rig.h"
#include "io/point_sequence.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace fs = std::filesystem;
  const auto parts = pvdb::fuzz::split_parts(data, size, 4);
  const fs::path kitti = pvdb::fuzz::scratch_dir() / "kitti";
  fs::remove_all(kitti);
  pvdb::fuzz::write_scratch("kitti/calib.txt", parts[0]);
  pvdb::fuzz::write_scratch("kitti/poses.txt", parts[1]);
  pvdb::fuzz::write_scratch("kitti/velodyne/000000.bin", parts[2]);
  pvdb::fuzz::write_scratch("kitti/labels/000000.label", parts[3]);
  pvdb::fuzz::returns_or_input_error([&] {
    const pvdb::PointSequence seq = pvdb::PointSequence::open(kitti);
    seq.load(0, true);
  });
  pvdb::fuzz::write_scratch("kitti/times.txt", parts[3]);
  const fs::path second = pvdb::fuzz::scratch_dir() / "kitti_second";
  fs::remove_all(second);
  fs::copy(kitti, second, fs::copy_options::recursive);
  pvdb::fuzz::returns_or_input_error([&] {
    const pvdb::PointRig rig = pvdb::PointRig::open({kitti, second});
    for (std::size_t i = 0; i < rig.size(); ++i) rig.load(i, false);
  });
  const fs::path points = pvdb::fuzz::scratch_dir() / "points";
  fs::remove_all(points);
  pvdb::fuzz::write_scratch("points/points/0.ply", parts[2]);
  pvdb::fuzz::write_scratch("points/pose/0.txt", parts[1]);
  if (!parts[0].empty()) pvdb::fuzz::write_scratch("points/panoptic_categories.json", parts[0]);
  pvdb::fuzz::returns_or_input_error([&] {
    const pvdb::PointSequence seq = pvdb::PointSequence::open(points);
    seq.load(0, seq.has_labels());
  });
  return 0;
}
