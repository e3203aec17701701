# pvdb_grids: the map's OpenVDB grids, .vdb save/load (checked first by vdb_guard), leaf helpers,
# mesh extraction.
file(GLOB grids_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_grids STATIC ${grids_sources})
target_include_directories(pvdb_grids PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_grids PUBLIC pvdb_io OpenVDB::openvdb TBB::tbb PRIVATE Blosc::blosc ZLIB::ZLIB)
