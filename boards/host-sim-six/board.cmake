# host-sim-six: builds for the machine it is built on; no CPU flags beyond the compiler's defaults.
set(FOVEA_BOARD_TRIPLE "")
set(FOVEA_BOARD_TOOLCHAIN "")
set(FOVEA_BOARD_CPU_FLAGS "")
