# fovea_hal: cameras and I/O behind interfaces. Shared code in src/, each backend in its own folder
# (sim/, replay/, v4l2/, libcamera/); sources are found by folder so adding a file needs no edit here.
file(GLOB_RECURSE FOVEA_HAL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/replay/*.cpp)
add_library(fovea_hal STATIC ${FOVEA_HAL_SOURCES})
add_library(fovea::hal ALIAS fovea_hal)
target_include_directories(fovea_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# hal shares only the plain data types of algo/ (ImageView, PlaneSet, Error, CameraIntrinsics), never its
# algorithms. imgcodecs is for the replay/sim backends (image files); hal tests that do not need it still link it.
target_link_libraries(fovea_hal PUBLIC fovea_algo nlohmann_json::nlohmann_json opencv_imgcodecs Threads::Threads)
fovea_target(fovea_hal)
