# fovea_hal: cameras and I/O behind interfaces. Shared code in src/, each backend in its own folder
# (sim/, replay/, v4l2/; libcamera/ is a module, below); sources are found by folder so adding a file needs no
# edit here.
file(GLOB_RECURSE FOVEA_HAL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/replay/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/decode/*.cpp)
add_library(fovea_hal STATIC ${FOVEA_HAL_SOURCES})
add_library(fovea::hal ALIAS fovea_hal)
target_include_directories(fovea_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# hal shares only the plain data types of algo/ (ImageView, PlaneSet, Error, CameraIntrinsics), never its
# algorithms. Image files (src/image_file.cpp) are read and written with libpng, TurboJPEG and libexif.
target_link_libraries(fovea_hal PUBLIC fovea_algo nlohmann_json::nlohmann_json Threads::Threads)
target_link_libraries(fovea_hal PRIVATE PkgConfig::libpng PkgConfig::libexif ${CMAKE_DL_LIBS})
# The simulator draws tags with libapriltag's apriltag_to_image, whose image_u8 helpers live in apriltag-utils.
target_link_libraries(fovea_hal PRIVATE apriltag::apriltag-utils)
# Video files are replayed through fovea_video.so (OpenCV's videoio, FFmpeg), loaded only when a video is
# replayed (replay/video_reader.cpp finds it at <bin>/../lib/fovea/). Everything that can replay depends on it.
add_library(fovea_video MODULE ${CMAKE_CURRENT_SOURCE_DIR}/video/fovea_video.cpp)
set_target_properties(fovea_video PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib/fovea)
target_link_libraries(fovea_video PRIVATE fovea_algo opencv_videoio opencv_core)
target_include_directories(fovea_video PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
fovea_target(fovea_video)
add_dependencies(fovea_hal fovea_video)
install(TARGETS fovea_video LIBRARY DESTINATION lib/fovea)
# The libcamera backend is fovea_libcamera.so, loaded only when a board has a libcamera camera
# (src/libcamera_module.cpp): libcamera's closure (gnutls, p11-kit, lttng-ust, libdw, ...) is ~5 MB of RSS in
# every process otherwise. Built where libcamera is found (Debian ships 0.0.3; docs/CAMERAS.md). It carries its
# own copies of the two small hal files its camera needs, not fovea_hal.
if(libcamera_FOUND)
  file(GLOB FOVEA_HAL_LIBCAMERA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libcamera/*.cpp)
  add_library(fovea_libcamera MODULE ${FOVEA_HAL_LIBCAMERA_SOURCES}
    ${CMAKE_CURRENT_SOURCE_DIR}/src/camera.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/clock.cpp)
  set_target_properties(fovea_libcamera PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib/fovea)
  # algo's plain types only (Error, ImageView): its include path, not its OpenCV and Eigen link line.
  target_include_directories(fovea_libcamera PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/algo/include)
  target_link_libraries(fovea_libcamera PRIVATE PkgConfig::libcamera)
  fovea_target(fovea_libcamera)
  add_dependencies(fovea_hal fovea_libcamera)
  install(TARGETS fovea_libcamera LIBRARY DESTINATION lib/fovea)
endif()
fovea_target(fovea_hal)
fovea_unity_target(fovea_hal)
# The simulator's renderer traces about a million rays per 1280x720 frame: optimised in debug builds too, so
# debug-build tests that render full-size frames (tests/fw/note) take seconds per frame, not twenty.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/sim/renderer.cpp PROPERTIES COMPILE_OPTIONS "$<$<CONFIG:Debug>:-O2>")
# The V4L2 backend and MJPG decoding: no OpenCV in them (their device test links -static into a VM's initramfs).
# MJPG decoding uses the libjpeg API (an arena memory manager: no allocation per frame); TurboJPEG's compressor
# makes the test and benchmark frames.
target_link_libraries(fovea_hal PUBLIC PkgConfig::turbojpeg PRIVATE PkgConfig::libjpeg)
