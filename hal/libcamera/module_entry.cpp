// fovea_libcamera.so's one export: the table fovea's loader (hal/src/libcamera_module.cpp) looks up.
#include "fovea/hal/libcamera/libcamera_camera.hpp"
#include "fovea/hal/libcamera/libcamera_module.hpp"

namespace {

fovea::hal::Camera* makeCamera(const fovea::hal::libcam::LibcameraConfig& config) {
  return new fovea::hal::libcam::LibcameraCamera(config);
}

constexpr fovea::hal::libcam::ModuleApi kApi{fovea::hal::libcam::kModuleApiVersion, &makeCamera,
                                             &fovea::hal::libcam::listLibcameraCameras};

}  // namespace

extern "C" __attribute__((visibility("default"))) const fovea::hal::libcam::ModuleApi* fovea_libcamera_module() {
  return &kApi;
}
