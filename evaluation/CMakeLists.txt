# pvdb_evaluation: 3D panoptic quality on ground-truth mesh vertices.
file(GLOB evaluation_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_evaluation STATIC ${evaluation_sources})
target_include_directories(pvdb_evaluation PUBLIC ${PROJECT_SOURCE_DIR})
# A prediction may be a map: evaluation reads it through the engine (evaluation/prediction.h).
target_link_libraries(pvdb_evaluation PUBLIC pvdb_engine pvdb_io nanoflann::nanoflann)
