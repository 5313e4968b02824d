# fovea_hal: cameras and I/O behind interfaces. Shared code in src/, each backend in its own folder
# (sim/, replay/, v4l2/, libcamera/); sources are found by folder so adding a file needs no edit here.
file(GLOB_RECURSE FOVEA_HAL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/replay/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/decode/*.cpp)
# The libcamera backend exists only where libcamera is found (Debian ships 0.0.3; see docs/CAMERAS.md).
if(libcamera_FOUND)
  file(GLOB_RECURSE FOVEA_HAL_LIBCAMERA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libcamera/*.cpp)
  list(APPEND FOVEA_HAL_SOURCES ${FOVEA_HAL_LIBCAMERA_SOURCES})
endif()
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
fovea_target(fovea_hal)
fovea_unity_target(fovea_hal)
# The simulator's renderer traces about a million rays per 1280x720 frame: optimised in debug builds too, so
# debug-build tests that render full-size frames (tests/fw/note) take seconds per frame, not twenty.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/sim/renderer.cpp PROPERTIES COMPILE_OPTIONS "$<$<CONFIG:Debug>:-O2>")
# The V4L2 backend and MJPG decoding: no OpenCV in them (their device test links -static into a VM's initramfs).
# MJPG decoding uses the libjpeg API (an arena memory manager: no allocation per frame); TurboJPEG's compressor
# makes the test and benchmark frames.
target_link_libraries(fovea_hal PUBLIC PkgConfig::turbojpeg PRIVATE PkgConfig::libjpeg)
if(libcamera_FOUND)
  target_link_libraries(fovea_hal PUBLIC PkgConfig::libcamera)
  target_compile_definitions(fovea_hal PUBLIC FOVEA_HAVE_LIBCAMERA=1)
endif()
