# libFuzzer targets (top-level option PVDB_FUZZ, clang only): one fuzz_<reader> per reader of
# outside data, plus make_seeds, which writes their seed corpus. scripts/fuzz builds and runs them.
file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
set(fuzz_targets "")
foreach(source ${fuzz_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE pvdb_grids)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  list(APPEND fuzz_targets ${name})
endforeach()
add_executable(make_seeds make_seeds.cpp)
target_link_libraries(make_seeds PRIVATE pvdb_grids opencv_imgcodecs)
add_custom_target(fuzz_all DEPENDS ${fuzz_targets} make_seeds)
