# fovea's tests: one Catch2 binary per layer, sources found by folder (tests/<layer>/**/*_test.cpp).
find_package(Catch2 2.13 REQUIRED)
include(Catch)

# The Catch2 main and the allocation counter, shared by every test binary.
add_library(fovea_test_main OBJECT main.cpp support/alloc_counter.cpp)
target_link_libraries(fovea_test_main PUBLIC Catch2::Catch2)
target_include_directories(fovea_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# The data folder beside the project (../shared/data); $FOVEA_DATA overrides it at run time.
get_filename_component(FOVEA_DEFAULT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
target_compile_definitions(fovea_test_main PUBLIC FOVEA_DEFAULT_DATA_DIR="${FOVEA_DEFAULT_DATA_DIR}")
fovea_target(fovea_test_main)

# Per-test time limit. Under qemu-user (the ARM presets) everything runs 10-30x slower: the simulator tests that
# take ~15 s natively in a debug build need minutes there, so emulated runs get more headroom.
if(CMAKE_CROSSCOMPILING)
  set(FOVEA_TEST_TIMEOUT_S 900)
else()
  set(FOVEA_TEST_TIMEOUT_S 300)
endif()

# fovea_add_test_binary(NAME DIR LIBS...): every *_test.cpp under DIR becomes part of the binary NAME.
function(fovea_add_test_binary name dir)
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cpp)
  # ctest splits test names on ";": such a name would run as two tests that match nothing and fail in CI only.
  # Said at configure time instead, with the file.
  foreach(source ${sources})
    file(STRINGS ${source} split_names REGEX "TEST_CASE\\(\"[^\"]*;")
    if(split_names)
      message(FATAL_ERROR "${source}: a TEST_CASE name with ';' (ctest splits names there): ${split_names}")
    endif()
  endforeach()
  add_executable(${name} ${sources})
  # imgcodecs (and videoio, to write a video for the replay test): fixtures and oracles only, never in fovea.
  target_link_libraries(${name} PRIVATE fovea_test_main ${ARGN} opencv_imgcodecs opencv_videoio)
  target_compile_definitions(${name} PRIVATE FOVEA_ENABLE_ASSERTS=1)
  fovea_target(${name})
  # Tests run from the project root so relative paths in fixtures resolve the same under ctest and by hand.
  # --warn NoTests: a test whose name does not resolve (ctest splits names on ";") fails instead of passing empty.
  catch_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} EXTRA_ARGS --warn NoTests
                       PROPERTIES TIMEOUT ${FOVEA_TEST_TIMEOUT_S})
endfunction()

fovea_add_test_binary(fovea_algo_tests algo fovea_algo)
fovea_add_test_binary(fovea_hal_tests hal fovea_hal)
fovea_add_test_binary(fovea_fw_tests fw fovea_fw)
# Firmware tests also reach the private headers of the composition root (pipelines, calib, cli helpers).
target_include_directories(fovea_fw_tests PRIVATE ${PROJECT_SOURCE_DIR}/firmware/src)
# Built where libcamera is found (hal/CMakeLists.txt): the tests that load it say when it is absent.
if(TARGET fovea_libcamera)
  target_compile_definitions(fovea_hal_tests PRIVATE FOVEA_TEST_LIBCAMERA_MODULE=1)
  target_compile_definitions(fovea_fw_tests PRIVATE FOVEA_TEST_LIBCAMERA_MODULE=1)
endif()

# Optional, host only: fovea's bundle adjuster checked against Ceres (libceres-dev is a test-only dependency,
# absent from the ARM sysroots, where this builds nothing and the algo tests say so).
find_package(Ceres QUIET)
if(Ceres_FOUND)
  fovea_add_test_binary(fovea_sfm_ceres_tests ceres fovea_algo fovea_hal Ceres::ceres)
  target_compile_definitions(fovea_algo_tests PRIVATE FOVEA_CERES_TESTS_BUILT=1)
endif()
