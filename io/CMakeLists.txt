# pvdb_io: readers and writers of outside data (sequences, segmentations, ground truth, PLY, JSON).
file(GLOB io_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pvdb_io STATIC ${io_sources})
target_include_directories(pvdb_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pvdb_io PUBLIC Eigen3::Eigen opencv_core opencv_imgproc
                                     nlohmann_json::nlohmann_json
                              PRIVATE PkgConfig::SPNG libjpeg-turbo::turbojpeg)
