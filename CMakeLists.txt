cmake_minimum_required(VERSION 3.18)
project(PanopticVDB VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Every library can go into a shared object (the Python module, the installed package).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # Paths relative to the source tree in the cache key, so a fresh clone elsewhere (as CI makes)
  # still hits the cache that earlier builds on this machine filled.
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR}
      CCACHE_NOHASHDIR=true ${CCACHE_PROGRAM})
endif()

# Debian ships OpenVDB's find module here rather than a config package.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB /usr/lib/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
# The .vdb check (grids/vdb_guard.cpp) decompresses chunks with the codecs OpenVDB uses.
find_package(Blosc REQUIRED)
find_package(ZLIB REQUIRED)
find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(nanoflann REQUIRED)
find_package(Catch2 2 REQUIRED)
# Image decoders that return their errors instead of printing them (libpng and libjpeg print).
find_package(libjpeg-turbo REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SPNG REQUIRED IMPORTED_TARGET spng)

add_compile_options(-Wall -Wextra)

# Optional instrumented builds (scripts/sanitize, scripts/fuzz); the default build is unaffected.
# PVDB_SANITIZE: a -fsanitize list, e.g. "address,undefined"; every error aborts except UBSan's
# alignment check, left recoverable so scripts/ubsan.supp can silence oneTBB's header.
set(PVDB_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined (empty: none)")
if(PVDB_SANITIZE)
  add_compile_options(-fsanitize=${PVDB_SANITIZE} -fno-sanitize-recover=all
                      -fsanitize-recover=alignment -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${PVDB_SANITIZE})
endif()
# PVDB_FUZZ: coverage-instrument everything for libFuzzer and add the tests/fuzz targets (clang).
option(PVDB_FUZZ "Build the libFuzzer targets of tests/fuzz (needs clang)" OFF)
if(PVDB_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

add_subdirectory(io)
add_subdirectory(association)
add_subdirectory(grids)
add_subdirectory(engine)
add_subdirectory(evaluation)
add_subdirectory(simulation)
add_subdirectory(apps)
# The Python module (pybind11). Left out of instrumented builds: a sanitized module cannot load
# into Debian's uninstrumented interpreter.
if(NOT PVDB_SANITIZE AND NOT PVDB_FUZZ)
  add_subdirectory(python)
endif()

enable_testing()
add_subdirectory(tests)
if(PVDB_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
