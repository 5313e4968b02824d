# Shared body of the ARM toolchain files: the caller sets FOVEA_TRIPLE, FOVEA_QEMU and CMAKE_SYSTEM_PROCESSOR.
# Compilers from Debian's crossbuild-essential, libraries from a per-architecture sysroot (scripts/sysroot),
# tests run under qemu-user. No CPU flags here: boards own those (boards/<name>/board.cmake).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_C_COMPILER ${FOVEA_TRIPLE}-gcc)
set(CMAKE_CXX_COMPILER ${FOVEA_TRIPLE}-g++)

if(NOT FOVEA_SYSROOT)
  if(DEFINED ENV{FOVEA_SYSROOT})
    set(FOVEA_SYSROOT $ENV{FOVEA_SYSROOT})
  elseif(DEFINED ENV{FOVEA_CACHE})
    set(FOVEA_SYSROOT $ENV{FOVEA_CACHE}/sysroot-${FOVEA_DEBIAN_ARCH})
  else()
    set(FOVEA_SYSROOT $ENV{HOME}/.cache/fovea/sysroot-${FOVEA_DEBIAN_ARCH})
  endif()
endif()
if(NOT EXISTS ${FOVEA_SYSROOT}/usr/lib/${FOVEA_TRIPLE})
  message(FATAL_ERROR "No ${FOVEA_DEBIAN_ARCH} sysroot at ${FOVEA_SYSROOT}: run scripts/sysroot ${FOVEA_DEBIAN_ARCH}")
endif()
set(CMAKE_SYSROOT ${FOVEA_SYSROOT})
set(CMAKE_FIND_ROOT_PATH ${FOVEA_SYSROOT})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# Debian 12 has no <triple>-pkg-config wrapper: point pkg-config at the sysroot's .pc files only.
set(ENV{PKG_CONFIG_SYSROOT_DIR} ${FOVEA_SYSROOT})
set(ENV{PKG_CONFIG_LIBDIR} ${FOVEA_SYSROOT}/usr/lib/${FOVEA_TRIPLE}/pkgconfig:${FOVEA_SYSROOT}/usr/share/pkgconfig)
set(ENV{PKG_CONFIG_PATH} "")

# Test binaries run under qemu-user with the sysroot as their library root (ctest and catch_discover_tests).
set(CMAKE_CROSSCOMPILING_EMULATOR ${FOVEA_QEMU};-L;${FOVEA_SYSROOT})
