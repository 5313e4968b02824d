// Finding and loading fovea's modules (module.hpp).
#include "fovea/hal/module.hpp"

#include <dlfcn.h>
#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <filesystem>

namespace fovea::hal {

std::string modulePath(const char* env_var, const char* file_name) {
  const char* env = std::getenv(env_var);
  if (env != nullptr && env[0] != '\0') return env;
  char exe[PATH_MAX] = {};
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof(exe) - 1);
  if (n <= 0) return file_name;  // left to the loader's search path
  const std::filesystem::path dir = std::filesystem::path(std::string(exe, static_cast<std::size_t>(n))).parent_path();
  return (dir / ".." / "lib" / "fovea" / file_name).lexically_normal().string();
}

LoadedModule loadModule(const std::string& path, const char* symbol) {
  LoadedModule m;
  m.path = path;
  void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* why = ::dlerror();
    m.error = why != nullptr ? why : "dlopen failed";
    return m;
  }
  m.entry = ::dlsym(handle, symbol);
  if (m.entry == nullptr) m.error = std::string("no ") + symbol + " in " + path;
  return m;
}

}  // namespace fovea::hal
