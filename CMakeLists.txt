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

# Debian ships OpenVDB's find module here rather than a config package (the installed
# PanopticVDBConfig.cmake looks in the same places).
set(PVDB_OPENVDB_MODULE_DIRS /usr/lib/x86_64-linux-gnu/cmake/OpenVDB /usr/lib/cmake/OpenVDB)
list(APPEND CMAKE_MODULE_PATH ${PVDB_OPENVDB_MODULE_DIRS})
find_package(OpenVDB REQUIRED)
# The .vdb check (grids/vdb_guard.cpp) decompresses chunks with the codecs OpenVDB uses.
find_package(Blosc REQUIRED)
find_package(ZLIB REQUIRED)
find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
# imgcodecs: for the tests only (io/image.h encodes and decodes images without it).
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

# --- The installable package -------------------------------------------------------------------
# `cmake --install` puts one shared library, libpanopticvdb.so, made of the objects of the static
# libraries above (nothing is compiled twice; the CLI and the tests keep linking the static ones),
# the library headers under include/panopticvdb/ in their folders ("engine/mapper.h"), the CLI,
# and a CMake package: find_package(PanopticVDB) gives PanopticVDB::panopticvdb (the library) and
# PanopticVDB::cli (the executable). The decoders and codecs the library uses privately (libspng,
# TurboJPEG, Blosc, zlib, nanoflann) stay out of its interface; the consumer needs only what the
# headers include: OpenVDB (with TBB), Eigen, OpenCV core and nlohmann_json.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(pvdb_static_libraries pvdb_io pvdb_association pvdb_grids pvdb_engine pvdb_evaluation
    pvdb_simulation)
add_library(panopticvdb_lib SHARED)
foreach(library ${pvdb_static_libraries})
  target_sources(panopticvdb_lib PRIVATE $<TARGET_OBJECTS:${library}>)
endforeach()
# Linked privately for their own (private) link dependencies only: every symbol is already in
# the objects, so the linker takes nothing from these archives.
target_link_libraries(panopticvdb_lib
  PRIVATE ${pvdb_static_libraries}
  PUBLIC OpenVDB::openvdb TBB::tbb Eigen3::Eigen opencv_core nlohmann_json::nlohmann_json)
target_include_directories(panopticvdb_lib INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/panopticvdb>)
target_compile_features(panopticvdb_lib INTERFACE cxx_std_17)
# 0.x: any minor release may change the ABI.
set_target_properties(panopticvdb_lib PROPERTIES OUTPUT_NAME panopticvdb EXPORT_NAME panopticvdb
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
set_target_properties(panopticvdb PROPERTIES EXPORT_NAME cli)

install(TARGETS panopticvdb_lib panopticvdb EXPORT PanopticVDBTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# Every library header (the contract of each is its opening comment); apps/ is the CLI's own.
foreach(folder io association grids engine evaluation simulation)
  install(DIRECTORY ${folder}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/panopticvdb/${folder}
          FILES_MATCHING PATTERN "*.h")
endforeach()
set(PVDB_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/PanopticVDB)
install(EXPORT PanopticVDBTargets NAMESPACE PanopticVDB:: DESTINATION ${PVDB_CMAKE_INSTALL_DIR})
configure_package_config_file(cmake/PanopticVDBConfig.cmake.in
  ${PROJECT_BINARY_DIR}/PanopticVDBConfig.cmake INSTALL_DESTINATION ${PVDB_CMAKE_INSTALL_DIR})
# 0.x: only the same minor version is compatible.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/PanopticVDBConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/PanopticVDBConfig.cmake
              ${PROJECT_BINARY_DIR}/PanopticVDBConfigVersion.cmake
        DESTINATION ${PVDB_CMAKE_INSTALL_DIR})
# The Python module goes where Debian's python3 looks under the prefix: lib/python3/dist-packages
# under /usr, lib/python3.X/dist-packages under /usr/local and other prefixes (which need a
# PYTHONPATH unless they are /usr or /usr/local).
if(TARGET pvdb_python)
  if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
    set(pvdb_python_default lib/python3/dist-packages)
  else()
    set(pvdb_python_default lib/python${PVDB_PYTHON_VERSION}/dist-packages)
  endif()
  set(PVDB_PYTHON_INSTALL_DIR ${pvdb_python_default} CACHE STRING
      "Install directory of the Python module, relative to CMAKE_INSTALL_PREFIX")
  install(TARGETS pvdb_python LIBRARY DESTINATION ${PVDB_PYTHON_INSTALL_DIR})
endif()

enable_testing()
add_subdirectory(tests)
if(PVDB_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
