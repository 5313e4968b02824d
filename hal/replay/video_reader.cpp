// Finds and loads fovea_video.so once (see video_reader.hpp), then opens videos through it.
#include "fovea/hal/replay/video_reader.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <filesystem>
#include <mutex>

namespace fovea::hal {
namespace {

struct Module {
  VideoOpenFunction open = nullptr;
  std::string path, error;
};

std::string defaultModulePath() {
  char exe[PATH_MAX] = {};
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof(exe) - 1);
  if (n <= 0) return "fovea_video.so";
  const std::filesystem::path dir = std::filesystem::path(std::string(exe, static_cast<std::size_t>(n))).parent_path();
  return (dir / ".." / "lib" / "fovea" / "fovea_video.so").lexically_normal().string();
}

// Loaded once and never unloaded: readers' code (their destructors too) lives in the module.
const Module& module() {
  static const Module loaded = [] {
    Module m;
    const char* env = std::getenv("FOVEA_VIDEO_MODULE");
    m.path = env != nullptr && env[0] != '\0' ? env : defaultModulePath();
    void* handle = ::dlopen(m.path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (handle == nullptr) {
      const char* why = ::dlerror();
      m.error = why != nullptr ? why : "dlopen failed";
      return m;
    }
    m.open = reinterpret_cast<VideoOpenFunction>(::dlsym(handle, kVideoOpenSymbol));
    if (m.open == nullptr) m.error = std::string("no ") + kVideoOpenSymbol + " in the module";
    return m;
  }();
  return loaded;
}

}  // namespace

Expected<std::unique_ptr<VideoReader>> openVideo(const std::string& path) {
  const Module& m = module();
  if (m.open == nullptr) {
    return std::unexpected(makeError(Errc::kUnsupported, "video files need the fovea_video module",
                                     "%s (set FOVEA_VIDEO_MODULE to its path)", m.error.c_str()));
  }
  std::unique_ptr<VideoReader> reader(m.open(path.c_str()));
  if (reader == nullptr) {
    return std::unexpected(makeError(Errc::kBadInput, "not a video FFmpeg can open", "%s", path.c_str()));
  }
  return reader;
}

}  // namespace fovea::hal
