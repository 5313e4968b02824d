# fovea_algo: header-heavy, pure algorithms. No I/O, no OS headers, no hal/ or firmware/.
add_library(fovea_algo INTERFACE)
add_library(fovea::algo ALIAS fovea_algo)
target_include_directories(fovea_algo INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fovea_algo INTERFACE
  Eigen3::Eigen opencv_core opencv_imgproc opencv_calib3d opencv_features2d apriltag::apriltag)
