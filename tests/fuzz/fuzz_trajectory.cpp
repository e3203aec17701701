// Fuzzes the trajectory and frame-list readers of the TUM, Replica and Redwood layouts.
#include "io/trajectory.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = pvdb::fuzz::write_scratch("trajectory.txt", data, size);
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_tum_trajectory(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_tum_file_list(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_matrix_per_line(path); });
  pvdb::fuzz::returns_or_input_error([&] { pvdb::read_log_trajectory(path); });
  return 0;
}
