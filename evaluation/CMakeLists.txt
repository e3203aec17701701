# pvdb_evaluation: 3D panoptic quality on ground-truth mesh vertices.
file(GLOB evaluation_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_evaluation STATIC ${evaluation_sources})
target_include_directories(pvdb_evaluation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_evaluation PUBLIC pvdb_io nanoflann::nanoflann)
