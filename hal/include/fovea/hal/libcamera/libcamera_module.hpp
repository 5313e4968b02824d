// libcamera cameras through fovea_libcamera.so, the module that holds the libcamera backend
// (libcamera_camera.hpp). fovea itself does not link libcamera: libcamera and what it pulls in (gnutls, p11-kit,
// lttng-ust, libdw, ...) cost every process ~5 MB of resident memory and their start-up, and only boards with a
// CSI camera use them. The module is loaded the first time a libcamera camera is made or listed, from
// $FOVEA_LIBCAMERA_MODULE, else <fovea's directory>/../lib/fovea/fovea_libcamera.so (module.hpp). Builds
// without libcamera have no module; then these calls say so.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/libcamera/libcamera_config.hpp"

namespace fovea::hal::libcam {

/// What the module exports (C linkage: `const ModuleApi* fovea_libcamera_module()`); `version` guards against
/// a module from another build.
struct ModuleApi {
  int version = 0;
  Camera* (*make_camera)(const LibcameraConfig& config) = nullptr;  ///< a closed camera; never null
  Expected<std::vector<std::string>> (*list_cameras)() = nullptr;
};
inline constexpr int kModuleApiVersion = 1;
inline constexpr const char* kModuleSymbol = "fovea_libcamera_module";
using ModuleEntry = const ModuleApi* (*)();

/// Loads the module at `path` (tests; the calls below use the default path once). kUnsupported names the path
/// and the loader's reason when it is missing, not a module or of another version.
[[nodiscard]] Expected<const ModuleApi*> loadModuleAt(const std::string& path);

/// A libcamera camera (closed: open() it). kUnsupported when the module cannot be loaded.
[[nodiscard]] Expected<std::unique_ptr<Camera>> makeCamera(const LibcameraConfig& config);
/// The ids of the cameras libcamera sees. kUnsupported when the module cannot be loaded.
[[nodiscard]] Expected<std::vector<std::string>> listCameras();

}  // namespace fovea::hal::libcam
