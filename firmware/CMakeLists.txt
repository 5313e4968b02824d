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

add_library(fovea_fw STATIC
  src/board.cpp
  ${FOVEA_EMBEDDED_BOARDS}
)
add_library(fovea::fw ALIAS fovea_fw)
target_include_directories(fovea_fw PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fovea_fw PUBLIC fovea_hal fovea_algo)
target_compile_definitions(fovea_fw PUBLIC FOVEA_VERSION="${PROJECT_VERSION}")
fovea_target(fovea_fw)

# The CLI: one file per subcommand under src/cli/, registered in src/cli/commands.cpp.
add_executable(fovea
  src/main.cpp
  src/cli/commands.cpp
  src/cli/cmd_board.cpp
)
target_include_directories(fovea PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fovea PRIVATE fovea_fw CLI11::CLI11)
fovea_target(fovea)
install(TARGETS fovea RUNTIME DESTINATION bin)
