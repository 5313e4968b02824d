# Raspberry Pi 4: Broadcom BCM2711, 4x Cortex-A72, on 32-bit Raspberry Pi OS (ARMv7 user space, hard float).
set(FOVEA_BOARD_TRIPLE arm-linux-gnueabihf)
set(FOVEA_BOARD_TOOLCHAIN ${CMAKE_CURRENT_LIST_DIR}/../../toolchains/arm-linux-gnueabihf.cmake)
set(FOVEA_BOARD_CPU_FLAGS "-mcpu=cortex-a72 -mfpu=neon-fp-armv8 -mfloat-abi=hard")
