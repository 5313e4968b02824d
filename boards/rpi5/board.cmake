# Raspberry Pi 5: Broadcom BCM2712, 4x Cortex-A76, 64-bit Raspberry Pi OS (Debian 12 based).
set(FOVEA_BOARD_TRIPLE aarch64-linux-gnu)
set(FOVEA_BOARD_TOOLCHAIN ${CMAKE_CURRENT_LIST_DIR}/../../toolchains/aarch64-linux-gnu.cmake)
set(FOVEA_BOARD_CPU_FLAGS "-mcpu=cortex-a76")
