# pvdb_simulation: procedural panoptic RGB-D scenes with exact ground truth.
file(GLOB simulation_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_simulation STATIC ${simulation_sources})
target_include_directories(pvdb_simulation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_simulation PUBLIC pvdb_io TBB::tbb)
