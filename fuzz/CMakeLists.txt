# libFuzzer targets (clang-14, preset host-fuzz): one per parser of outside input. Each target compiles only the
# sources it exercises, so the fuzz build does not depend on the whole tree building with clang.
# scripts/fuzz TARGET --time S runs one; scripts/test --only fuzz runs each for a bounded time.
set(FOVEA_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)

# fovea_fuzz_target(NAME SOURCES... [LIBS libs...])
function(fovea_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name}_fuzz ${name}_fuzz.cpp ${ARG_UNPARSED_ARGUMENTS})
  target_include_directories(${name}_fuzz PRIVATE
    ${PROJECT_SOURCE_DIR}/algo/include ${PROJECT_SOURCE_DIR}/hal/include ${PROJECT_SOURCE_DIR}/firmware/include
    ${PROJECT_SOURCE_DIR}/firmware/src ${CMAKE_CURRENT_BINARY_DIR})
  target_compile_options(${name}_fuzz PRIVATE ${FOVEA_FUZZ_FLAGS} -Wall -Wextra -Werror)
  target_link_options(${name}_fuzz PRIVATE ${FOVEA_FUZZ_FLAGS})
  target_link_libraries(${name}_fuzz PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json ${ARG_LIBS})
endfunction()

# The board parser needs the embedded boards (generated as in firmware/).
set(FOVEA_FUZZ_BOARDS ${CMAKE_CURRENT_BINARY_DIR}/embedded_boards.cpp)
file(GLOB FOVEA_BOARD_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/boards/*/board.json)
add_custom_command(OUTPUT ${FOVEA_FUZZ_BOARDS}
  COMMAND ${CMAKE_COMMAND} -DBOARDS_DIR=${PROJECT_SOURCE_DIR}/boards -DOUT=${FOVEA_FUZZ_BOARDS}
          -P ${PROJECT_SOURCE_DIR}/firmware/embed_boards.cmake
  DEPENDS ${FOVEA_BOARD_FILES} ${PROJECT_SOURCE_DIR}/firmware/embed_boards.cmake)

set(HAL ${PROJECT_SOURCE_DIR}/hal)
fovea_fuzz_target(board ${PROJECT_SOURCE_DIR}/firmware/src/board.cpp ${PROJECT_SOURCE_DIR}/firmware/src/nt4/topic_sets.cpp
  ${HAL}/src/json.cpp ${FOVEA_FUZZ_BOARDS})  # topic_sets: the cameras' "nt4" objects
fovea_fuzz_target(layout ${HAL}/src/field_layout_io.cpp ${HAL}/src/json.cpp)
# Calibration importers: fovea's and PhotonVision's JSON, OpenCV's FileStorage YAML/XML (read by fovea's own
# reader, opencv_storage.cpp: no OpenCV in these targets, so all of the parsing is instrumented).
set(FOVEA_FUZZ_CALIBRATION_SOURCES ${HAL}/src/calibration_io.cpp ${HAL}/src/opencv_storage.cpp ${HAL}/src/json.cpp)
fovea_fuzz_target(calibration ${FOVEA_FUZZ_CALIBRATION_SOURCES})
fovea_fuzz_target(opencv_calibration ${FOVEA_FUZZ_CALIBRATION_SOURCES})
# Image files (PNG, JPEG, PGM/PPM) as replay, calibration and offline SfM read them.
set(FOVEA_FUZZ_IMAGE_LIBS opencv_core opencv_imgproc PkgConfig::libpng PkgConfig::turbojpeg PkgConfig::libexif)
fovea_fuzz_target(image ${HAL}/src/image_file.cpp LIBS ${FOVEA_FUZZ_IMAGE_LIBS})
# The recording's readers (recording.cpp also holds the writer, which writes images).
fovea_fuzz_target(camera_json ${HAL}/src/recording.cpp ${HAL}/src/json.cpp ${HAL}/src/image_file.cpp
  LIBS ${FOVEA_FUZZ_IMAGE_LIBS})
fovea_fuzz_target(frames_csv ${HAL}/src/recording.cpp ${HAL}/src/json.cpp ${HAL}/src/image_file.cpp
  LIBS ${FOVEA_FUZZ_IMAGE_LIBS})
# The MJPG decode path of the V4L2 and replay cameras (libjpeg with fovea's arena memory manager).
fovea_fuzz_target(mjpeg ${HAL}/decode/mjpeg_decoder.cpp LIBS PkgConfig::libjpeg)
# NT4: the server's text (JSON) and binary (MessagePack) frames, through the parsers and the client core.
set(FW_NT4 ${PROJECT_SOURCE_DIR}/firmware/src/nt4)
set(FOVEA_FUZZ_NT4_SOURCES ${FW_NT4}/client_core.cpp ${FW_NT4}/codec.cpp ${FW_NT4}/messages.cpp ${FW_NT4}/value.cpp)
fovea_fuzz_target(nt4_text ${FOVEA_FUZZ_NT4_SOURCES})
fovea_fuzz_target(nt4_binary ${FOVEA_FUZZ_NT4_SOURCES})
