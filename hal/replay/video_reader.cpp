// Finds and loads fovea_video.so once (see video_reader.hpp), then opens videos through it.
#include "fovea/hal/replay/video_reader.hpp"

#include "fovea/hal/module.hpp"

namespace fovea::hal {
namespace {

struct Module {
  VideoOpenFunction open = nullptr;
  std::string path, error;
};

// Loaded once and never unloaded: readers' code (their destructors too) lives in the module.
const Module& module() {
  static const Module loaded = [] {
    const LoadedModule m = loadModule(modulePath("FOVEA_VIDEO_MODULE", "fovea_video.so"), kVideoOpenSymbol);
    return Module{reinterpret_cast<VideoOpenFunction>(m.entry), m.path, m.error};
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
