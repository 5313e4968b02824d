# fovea: a fixed-memory vision stack for robot coprocessors. Top-level build: dependencies, layers, tests.
cmake_minimum_required(VERSION 3.25)
project(fovea VERSION 0.1.0 DESCRIPTION "Fixed-memory vision stack for robot coprocessors" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 23)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(FOVEA_BUILD_TESTS "Build the Catch2 test executables" ON)
option(FOVEA_ASSERTS "Enable FOVEA_ASSERT invariant checks" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

include(cmake/FoveaTargets.cmake)

# Dependencies: Debian 12 packages only (scripts/setup installs them; the ARM sysroots carry the same list).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# algo/ uses core, imgproc, calib3d, features2d; imgcodecs, videoio and aruco (contrib) only in firmware tools.
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc calib3d features2d imgcodecs videoio aruco)
find_package(apriltag REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(libcamera IMPORTED_TARGET libcamera)
pkg_check_modules(turbojpeg REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(libyuv IMPORTED_TARGET libyuv)
pkg_check_modules(libexif REQUIRED IMPORTED_TARGET libexif)
pkg_check_modules(libsystemd IMPORTED_TARGET libsystemd)
find_package(Threads REQUIRED)

add_subdirectory(algo)
add_subdirectory(hal)
add_subdirectory(firmware)
add_subdirectory(bench)

if(FOVEA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
