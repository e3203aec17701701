# The panopticvdb command line: one executable, one file per subcommand.
# The mapping flags (options.cpp) are a library of their own: the Python module takes the same
# keywords with the same defaults and checks.
add_library(pvdb_mapper_flags STATIC options.cpp)
target_include_directories(pvdb_mapper_flags PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_mapper_flags PUBLIC pvdb_engine CLI11::CLI11)

file(GLOB app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(panopticvdb main.cpp huge_pages.cpp ${app_sources})
target_link_libraries(panopticvdb PRIVATE pvdb_mapper_flags pvdb_engine pvdb_evaluation
                                          pvdb_simulation CLI11::CLI11)
target_compile_definitions(panopticvdb PRIVATE PVDB_VERSION="${PROJECT_VERSION}")
