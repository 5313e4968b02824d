# fovea_algo: header-heavy, pure algorithms. No I/O, no OS headers, no hal/ or firmware/.
# The few sources are functions whose Eigen instantiations (dense eigen-decompositions) are too costly to compile
# in every translation unit that includes their header; everything else stays in headers.
add_library(fovea_algo STATIC
  src/sfm/five_point.cpp
  src/sfm/p3p.cpp
  src/sfm/sift.cpp
  src/sfm/gaussian_blur.cpp)
add_library(fovea::algo ALIAS fovea_algo)
target_include_directories(fovea_algo PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fovea_algo PUBLIC
  Eigen3::Eigen opencv_core opencv_imgproc opencv_calib3d opencv_features2d apriltag::apriltag)
# fovea_video and fovea_libcamera are modules (shared objects) that link it.
set_target_properties(fovea_algo PROPERTIES POSITION_INDEPENDENT_CODE ON)
fovea_target(fovea_algo)
# SIFT's window loops take square roots of sums of squares (never of negatives) and select between computed
# angles: without errno to set (-fno-math-errno) and with floating-point exceptions masked, as fovea always runs
# them (-fno-trapping-math), the compiler vectorises both instead of a libm call and a branch per sample.
set_source_files_properties(src/sfm/sift.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
