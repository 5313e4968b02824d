// Loads fovea_libcamera.so once and makes libcamera cameras through it (libcamera_module.hpp).
#include "fovea/hal/libcamera/libcamera_module.hpp"

#include "fovea/hal/module.hpp"

namespace fovea::hal::libcam {

Expected<const ModuleApi*> loadModuleAt(const std::string& path) {
  const LoadedModule m = loadModule(path, kModuleSymbol);
  if (m.entry == nullptr) {
    return std::unexpected(makeError(Errc::kUnsupported,
                                     "libcamera cameras need the fovea_libcamera module (built where libcamera is "
                                     "found; FOVEA_LIBCAMERA_MODULE overrides where it is looked for)",
                                     "%s", m.error.c_str()));
  }
  const ModuleApi* api = reinterpret_cast<ModuleEntry>(m.entry)();
  if (api == nullptr || api->version != kModuleApiVersion || api->make_camera == nullptr ||
      api->list_cameras == nullptr) {
    return std::unexpected(makeError(Errc::kUnsupported, "the fovea_libcamera module is from another fovea build",
                                     "%s: interface version %d, this fovea wants %d", path.c_str(),
                                     api != nullptr ? api->version : -1, kModuleApiVersion));
  }
  return api;
}

namespace {

// Loaded on first use and kept: cameras made by the module run its code until the process ends.
const Expected<const ModuleApi*>& module() {
  static const Expected<const ModuleApi*> loaded =
      loadModuleAt(modulePath("FOVEA_LIBCAMERA_MODULE", "fovea_libcamera.so"));
  return loaded;
}

}  // namespace

Expected<std::unique_ptr<Camera>> makeCamera(const LibcameraConfig& config) {
  const auto& api = module();
  if (!api) return std::unexpected(api.error());
  return std::unique_ptr<Camera>((*api)->make_camera(config));
}

Expected<std::vector<std::string>> listCameras() {
  const auto& api = module();
  if (!api) return std::unexpected(api.error());
  return (*api)->list_cameras();
}

}  // namespace fovea::hal::libcam
