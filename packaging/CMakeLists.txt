# Installation layout and the Debian package (CPack): binary, boards, docs, the systemd unit, /etc/fovea.
include(GNUInstallDirs)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/boards/ DESTINATION ${CMAKE_INSTALL_DATADIR}/fovea/boards
        FILES_MATCHING PATTERN "board.json")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} FILES_MATCHING PATTERN "*.md")
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES fovea.service DESTINATION lib/systemd/system)  # under the /usr prefix: /usr/lib/systemd/system
# The board the service runs: the package's default is the board it was built for (FOVEA_BOARD), else host-sim.
if(FOVEA_BOARD)
  set(FOVEA_PACKAGE_BOARD ${FOVEA_BOARD})
else()
  set(FOVEA_PACKAGE_BOARD host-sim)
endif()
install(FILES ${PROJECT_SOURCE_DIR}/boards/${FOVEA_PACKAGE_BOARD}/board.json DESTINATION /etc/fovea)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME fovea)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "fovea maintainers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
if(CMAKE_CROSSCOMPILING)
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE ${FOVEA_DEBIAN_ARCH})
endif()
# Debian 12 runtime packages of what the binary links (dpkg-shlibdeps cannot look inside a cross sysroot).
# imgcodecs comes installed with libopencv-contrib406 (aruco) and videoio is for the video module
# (/usr/lib/fovea/fovea_video.so), but the fovea binary maps neither: videoio is loaded only to replay a video.
set(CPACK_DEBIAN_PACKAGE_DEPENDS
    "libc6 (>= 2.36), libstdc++6 (>= 12), libopencv-core406, libopencv-imgproc406, libopencv-calib3d406, \
libopencv-features2d406, libopencv-videoio406, libopencv-contrib406, libapriltag3, \
libjpeg62-turbo, libturbojpeg0, libpng16-16, libexif12, adduser")
# The libcamera module (/usr/lib/fovea/fovea_libcamera.so, for CSI cameras) needs Debian 12's libcamera; fovea
# itself does not map it.
if(TARGET fovea_libcamera)
  string(APPEND CPACK_DEBIAN_PACKAGE_DEPENDS ", libcamera0.0.3")
endif()
# conffiles: dpkg keeps the user's edits of the board file across upgrades.
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${CMAKE_CURRENT_SOURCE_DIR}/postinst;${CMAKE_CURRENT_SOURCE_DIR}/prerm;${CMAKE_CURRENT_SOURCE_DIR}/conffiles")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
