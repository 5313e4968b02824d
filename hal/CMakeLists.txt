# fovea_hal: cameras and I/O behind interfaces. Each backend lives in its own folder and adds its sources here.
add_library(fovea_hal STATIC
  src/clock.cpp
  src/camera.cpp
  src/json.cpp
)
add_library(fovea::hal ALIAS fovea_hal)
target_include_directories(fovea_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# hal shares only the plain data types of algo/core (ImageView, PlaneSet, Error), never its algorithms.
target_link_libraries(fovea_hal PUBLIC fovea_algo nlohmann_json::nlohmann_json)
fovea_target(fovea_hal)
