# Cross-compiling for 32-bit ARM Linux with hard float (Raspberry Pi OS 32-bit).
set(CMAKE_SYSTEM_PROCESSOR armv7l)
set(FOVEA_TRIPLE arm-linux-gnueabihf)
set(FOVEA_DEBIAN_ARCH armhf)
set(FOVEA_QEMU qemu-arm)
include(${CMAKE_CURRENT_LIST_DIR}/linux-cross.cmake)
