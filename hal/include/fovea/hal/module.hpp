// fovea's optional back-ends as shared modules (fovea_video.so, fovea_libcamera.so), loaded the first time they
// are needed: their libraries (FFmpeg's ~240, libcamera's TLS and tracing stack) then cost nothing to the
// processes that never use them. A module is found at $<env_var> when set, else at
// <fovea's directory>/../lib/fovea/<file_name>: the build tree's lib/fovea/, and /usr/lib/fovea/ in the package.
#pragma once

#include <string>

namespace fovea::hal {

struct LoadedModule {
  void* entry = nullptr;  ///< the looked-up symbol; null on failure
  std::string path;       ///< where the module was looked for
  std::string error;      ///< dlopen's or dlsym's message when entry is null
};

/// Where `file_name` is looked for: $env_var if set and non-empty, else beside fovea's binary (see above).
[[nodiscard]] std::string modulePath(const char* env_var, const char* file_name);

/// dlopen(path) (RTLD_NOW | RTLD_LOCAL, never closed: objects made by the module keep its code) and dlsym(symbol).
/// Allocates; call it once per module and keep the result.
[[nodiscard]] LoadedModule loadModule(const std::string& path, const char* symbol);

}  // namespace fovea::hal
