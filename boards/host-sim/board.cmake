# host-sim: builds for the host; no CPU flags beyond the compiler's defaults.
set(FOVEA_BOARD_TRIPLE "")
set(FOVEA_BOARD_CPU_FLAGS "")
