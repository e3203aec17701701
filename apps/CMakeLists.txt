# The panopticvdb command line: one executable, one file per subcommand.
file(GLOB app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(panopticvdb ${app_sources})
target_link_libraries(panopticvdb PRIVATE pvdb_engine pvdb_evaluation pvdb_simulation CLI11::CLI11)
target_compile_definitions(panopticvdb PRIVATE PVDB_VERSION="${PROJECT_VERSION}")
