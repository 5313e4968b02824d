# Orange Pi 5: Rockchip RK3588, 4x Cortex-A76 + 4x Cortex-A55, 64-bit Debian/Ubuntu.
set(FOVEA_BOARD_TRIPLE aarch64-linux-gnu)
set(FOVEA_BOARD_TOOLCHAIN ${CMAKE_CURRENT_LIST_DIR}/../../toolchains/aarch64-linux-gnu.cmake)
# big.LITTLE tuning for both core types; the code still runs on any ARMv8.2-A core.
set(FOVEA_BOARD_CPU_FLAGS "-mcpu=cortex-a76.cortex-a55")
