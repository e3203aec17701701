# A project outside PanopticVDB's tree that uses its installed CMake package, as a user would;
# the install_consumer test (tests/CMakeLists.txt) configures it against a fresh install.
cmake_minimum_required(VERSION 3.18)
project(pvdb_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(PanopticVDB 0.1 REQUIRED)

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE PanopticVDB::panopticvdb)
target_compile_definitions(consumer PRIVATE PVDB_CLI="$<TARGET_FILE:PanopticVDB::cli>"
                                            PVDB_PACKAGE_VERSION="${PanopticVDB_VERSION}")

# Every installed header compiles on its own, in its installed place, with only the package's
# usage requirements: one translation unit per header.
get_target_property(include_dirs PanopticVDB::panopticvdb INTERFACE_INCLUDE_DIRECTORIES)
list(GET include_dirs 0 include_dir)
file(GLOB_RECURSE headers RELATIVE ${include_dir} ${include_dir}/*.h)
if(NOT headers)
  message(FATAL_ERROR "no headers installed under ${include_dir}")
endif()
set(header_units "")
foreach(header ${headers})
  string(MAKE_C_IDENTIFIER ${header} unit)
  set(unit ${CMAKE_CURRENT_BINARY_DIR}/headers/${unit}.cpp)
  file(CONFIGURE OUTPUT ${unit} CONTENT "#include \"${header}\"\n")
  list(APPEND header_units ${unit})
endforeach()
add_library(header_check OBJECT ${header_units})
target_link_libraries(header_check PRIVATE PanopticVDB::panopticvdb)
add_dependencies(consumer header_check)
