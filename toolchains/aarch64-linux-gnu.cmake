# Cross-compiling for 64-bit ARM Linux (Orange Pi 5, Raspberry Pi 4/5 with a 64-bit OS).
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(FOVEA_TRIPLE aarch64-linux-gnu)
set(FOVEA_DEBIAN_ARCH arm64)
set(FOVEA_QEMU qemu-aarch64)
include(${CMAKE_CURRENT_LIST_DIR}/linux-cross.cmake)
