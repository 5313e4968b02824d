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
option(FOVEA_FUZZ "Build only the libFuzzer targets in fuzz/ (clang-14: preset host-fuzz)" OFF)
# Batches of 8 sources per compiler run for fovea_hal, fovea_fw and fovea (CMake's unity build): their headers
# (Eigen, OpenCV, CLI11, nlohmann-json) are parsed once per batch instead of once per file, which is most of the
# compile time. On in host-release (the demo's cold build on a fresh machine) and the cross presets; off where
# people edit and rebuild one file (host-debug, the sanitizers). Tests are never batched.
option(FOVEA_UNITY_BUILD "Compile fovea_hal, fovea_fw and fovea in batches of 8 sources" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

include(cmake/FoveaTargets.cmake)

# A board's CPU flags (boards/<name>/board.cmake), e.g. -DFOVEA_BOARD=orangepi5 with the aarch64 preset. The
# toolchain files carry none: the same toolchain serves every board of an architecture.
set(FOVEA_BOARD "" CACHE STRING "Build with this board's CPU flags (a folder under boards/)")
if(FOVEA_BOARD)
  if(NOT EXISTS ${PROJECT_SOURCE_DIR}/boards/${FOVEA_BOARD}/board.cmake)
    message(FATAL_ERROR "FOVEA_BOARD=${FOVEA_BOARD}: no boards/${FOVEA_BOARD}/board.cmake")
  endif()
  include(${PROJECT_SOURCE_DIR}/boards/${FOVEA_BOARD}/board.cmake)
  if(FOVEA_BOARD_TRIPLE AND NOT CMAKE_CXX_COMPILER MATCHES "${FOVEA_BOARD_TRIPLE}")
    message(FATAL_ERROR "board ${FOVEA_BOARD} is built with ${FOVEA_BOARD_TRIPLE}; use its toolchain "
                        "(${FOVEA_BOARD_TOOLCHAIN})")
  endif()
  separate_arguments(FOVEA_BOARD_CPU_FLAG_LIST UNIX_COMMAND "${FOVEA_BOARD_CPU_FLAGS}")
  add_compile_options(${FOVEA_BOARD_CPU_FLAG_LIST})
  message(STATUS "fovea: board ${FOVEA_BOARD}, CPU flags: ${FOVEA_BOARD_CPU_FLAGS}")
endif()

# Dependencies: Debian 12 packages only (scripts/setup installs them; the ARM sysroots carry the same list).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# algo/ uses core, imgproc, calib3d, features2d; aruco (contrib) only the firmware's baselines. imgcodecs and
# videoio are never linked into fovea (their ~240 dependent libraries cost every process ~60 MB of RSS at
# start-up): image files go through hal/image_file.hpp, video files through the fovea_video module
# (hal/video/), and only tests and benchmarks link imgcodecs, as an oracle and to make fixtures.
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc calib3d features2d imgcodecs videoio aruco)
find_package(apriltag REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(libcamera IMPORTED_TARGET libcamera)
pkg_check_modules(turbojpeg REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(libjpeg REQUIRED IMPORTED_TARGET libjpeg)
pkg_check_modules(libyuv IMPORTED_TARGET libyuv)
pkg_check_modules(libexif REQUIRED IMPORTED_TARGET libexif)
pkg_check_modules(libpng REQUIRED IMPORTED_TARGET libpng)
pkg_check_modules(libsystemd IMPORTED_TARGET libsystemd)
find_package(Threads REQUIRED)

if(FOVEA_FUZZ)
  # The fuzz build compiles only what each target exercises (see fuzz/CMakeLists.txt).
  add_subdirectory(fuzz)
  return()
endif()

add_subdirectory(algo)
add_subdirectory(hal)
add_subdirectory(firmware)
add_subdirectory(bench)
add_subdirectory(packaging)

if(FOVEA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
