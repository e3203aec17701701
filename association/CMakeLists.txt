# pvdb_association: likelihoods, the LAP solver, the greedy baseline, the matching policy.
file(GLOB association_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_association STATIC ${association_sources})
target_include_directories(pvdb_association PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_association PUBLIC Eigen3::Eigen)
