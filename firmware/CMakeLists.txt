# fovea_fw: the composition root (boards, daemon, publishers, CLI commands) and the `fovea` executable.

# Every board.json is compiled in, so `fovea` runs on the embedded host-sim board with no files around it.
file(GLOB FOVEA_BOARD_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/boards/*/board.json)
set(FOVEA_EMBEDDED_BOARDS ${CMAKE_CURRENT_BINARY_DIR}/embedded_boards.cpp)
add_custom_command(
  OUTPUT ${FOVEA_EMBEDDED_BOARDS}
  COMMAND ${CMAKE_COMMAND} -DBOARDS_DIR=${PROJECT_SOURCE_DIR}/boards -DOUT=${FOVEA_EMBEDDED_BOARDS}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_boards.cmake
  DEPENDS ${FOVEA_BOARD_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_boards.cmake
  COMMENT "Embedding board definitions")

# Everything under src/ except main.cpp and the CLI (src/cli/) is the library; found by folder.
file(GLOB_RECURSE FOVEA_FW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(FILTER FOVEA_FW_SOURCES EXCLUDE REGEX "/src/(main\\.cpp|cli/)")
add_library(fovea_fw STATIC ${FOVEA_FW_SOURCES} ${FOVEA_EMBEDDED_BOARDS})
add_library(fovea::fw ALIAS fovea_fw)
target_include_directories(fovea_fw PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fovea_fw PUBLIC fovea_hal fovea_algo opencv_aruco
  PkgConfig::turbojpeg PkgConfig::libexif Threads::Threads)
target_compile_definitions(fovea_fw PUBLIC FOVEA_VERSION="${PROJECT_VERSION}")
fovea_target(fovea_fw)
fovea_unity_target(fovea_fw)
# The NT4 client's Boost.Beast handlers hold types of its anonymous namespace, which GCC refuses in a
# batch (-Wsubobject-linkage): it compiles alone.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/nt4/client.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

# The CLI: one file per subcommand (src/cli/cmd_<name>.cpp), each registering itself (see commands.hpp).
file(GLOB FOVEA_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/cli/*.cpp)
add_executable(fovea src/main.cpp ${FOVEA_CLI_SOURCES})
target_include_directories(fovea PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fovea PRIVATE fovea_fw CLI11::CLI11)
fovea_target(fovea)
fovea_unity_target(fovea)
install(TARGETS fovea RUNTIME DESTINATION bin)
