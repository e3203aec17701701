# One Catch2 executable per test_*.cpp (one file per unit); ctest discovers the test cases.
# The file name's prefix picks the library under test, so a unit test builds only what it needs:
#   test_io_* -> pvdb_io, test_association_* -> pvdb_association, test_grids_* -> pvdb_grids,
#   test_evaluation_* -> pvdb_evaluation, test_simulation_* -> pvdb_simulation,
#   anything else (engine, CLI, end-to-end) -> everything plus the panopticvdb executable.
include(Catch)
add_library(pvdb_catch_main OBJECT catch_main.cpp)
target_link_libraries(pvdb_catch_main PUBLIC Catch2::Catch2)
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source} $<TARGET_OBJECTS:pvdb_catch_main>)
  set(needs_cli OFF)
  if(name MATCHES "^test_(io|association|grids|evaluation|simulation)_")
    target_link_libraries(${name} PRIVATE pvdb_${CMAKE_MATCH_1})
  else()
    target_link_libraries(${name} PRIVATE pvdb_engine pvdb_evaluation pvdb_simulation)
    set(needs_cli ON)
  endif()
  target_link_libraries(${name} PRIVATE Catch2::Catch2)
  target_compile_definitions(${name} PRIVATE
    PVDB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PVDB_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data")
  if(needs_cli)
    target_compile_definitions(${name} PRIVATE PVDB_CLI="$<TARGET_FILE:panopticvdb>")
    add_dependencies(${name} panopticvdb)
  endif()
  if(name STREQUAL "test_cli_batch_slurm")
    # Brings up a private Slurm cluster (scripts/slurm_local) and runs three scenes through it:
    # about a minute on two cores. Label `slurm`: scripts/sanitize leaves it out.
    catch_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
      PROPERTIES TIMEOUT 300 LABELS slurm)
  else()
    catch_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  endif()
endforeach()
