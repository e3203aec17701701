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
  # OpenCV's imgcodecs is the tests' reference codec and fixture writer only: the product does
  # without it (see io/image.h).
  target_link_libraries(${name} PRIVATE Catch2::Catch2 opencv_imgcodecs)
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

# The Python module's tests (Debian's pytest), against the module in build/python and the CLI.
if(TARGET pvdb_python)
  add_test(NAME python_module
           COMMAND ${PVDB_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_module PROPERTIES
    TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${PVDB_PYTHON_DIR};PVDB_CLI=$<TARGET_FILE:panopticvdb>;PVDB_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()

# install_consumer: `cmake --install` into build/tests/install_consumer/prefix, then an
# out-of-tree project (tests/consumer) finds the package there, builds against it and checks a
# reconstruction and the installed CLI. Plain builds only: a sanitizer or fuzzer build's library
# needs its instrumentation runtime in the consumer too, and scripts/tsan and scripts/fuzz build
# only some targets, so the install would be incomplete.
if(NOT PVDB_SANITIZE AND NOT PVDB_FUZZ)
  add_test(NAME install_consumer
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                   -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_consumer
                   -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -DBUILD_TYPE=$<CONFIG>
                   -DCCACHE=${CCACHE_PROGRAM} -DPYTHON=${PVDB_PYTHON_EXECUTABLE}
                   -DPYTHON_DIR=${PVDB_PYTHON_INSTALL_DIR}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer.cmake)
  # The consumer build compiles on two cores.
  set_tests_properties(install_consumer PROPERTIES TIMEOUT 900 PROCESSORS 2)
endif()
