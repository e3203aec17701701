# pvdb_engine: a frame's way through the system, from preprocessing to votes (the Mapper).
file(GLOB engine_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_engine STATIC ${engine_sources})
target_include_directories(pvdb_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_engine PUBLIC pvdb_grids pvdb_association pvdb_io TBB::tbb)
# Pass 1's projections and the depth clipping vectorise only when float comparisons are not taken
# to trap; the project never enables floating-point exceptions, and no result changes.
set_source_files_properties(integrator.cpp preprocess.cpp PROPERTIES COMPILE_OPTIONS
                            -fno-trapping-math)
