// The allocation hooks behind AllocGuard: malloc-family replacement (glibc) or sanitizer hooks (ASan, TSan).
#include "support/alloc_counter.hpp"

#include <atomic>
#include <cstddef>
#include <cstdlib>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
// A sanitizer owns malloc (replacing it here would bypass its interceptors); both runtimes run these hooks.
#define FOVEA_ALLOC_VIA_SANITIZER 1
// From the sanitizers' public allocator interface (sanitizer/allocator_interface.h, which GCC does not ship;
// libasan and libtsan export the function).
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*, std::size_t),
                                                         void (*free_hook)(const volatile void*));
#else
#define FOVEA_ALLOC_VIA_SANITIZER 0
#endif

namespace fovea::test {
namespace {

// Thread-local state uses the initial-exec model: reading it from inside malloc must not itself allocate
// (dynamic TLS blocks are allocated with malloc on first touch).
#define FOVEA_TLS thread_local __attribute__((tls_model("initial-exec")))

FOVEA_TLS bool t_counting = false;
FOVEA_TLS std::uint64_t t_allocations = 0;
FOVEA_TLS std::uint64_t t_bytes = 0;

std::atomic<bool> g_counting{false};
std::atomic<std::uint64_t> g_allocations{0};
std::atomic<std::uint64_t> g_bytes{0};

inline void noteAllocation(std::size_t bytes) {
  if (t_counting) {
    ++t_allocations;
    t_bytes += bytes;
  }
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    g_bytes.fetch_add(bytes, std::memory_order_relaxed);
  }
}

}  // namespace

AllocGuard::AllocGuard(AllocScope scope) : scope_(scope) {
  if (scope_ == AllocScope::kThisThread) {
    t_allocations = 0;
    t_bytes = 0;
    t_counting = true;
  } else {
    g_allocations = 0;
    g_bytes = 0;
    g_counting = true;
  }
}

AllocGuard::~AllocGuard() {
  if (scope_ == AllocScope::kThisThread) {
    t_counting = false;
  } else {
    g_counting = false;
  }
}

AllocCounts AllocGuard::counts() const {
  if (scope_ == AllocScope::kThisThread) return {t_allocations, t_bytes};
  return {g_allocations.load(), g_bytes.load()};
}

#if FOVEA_ALLOC_VIA_SANITIZER

namespace {
void onMalloc(const volatile void* /*ptr*/, std::size_t size) { noteAllocation(size); }
void onFree(const volatile void* /*ptr*/) {}
// Installed before main() runs, so every test binary counts from the start.
const int g_hooks_installed = __sanitizer_install_malloc_and_free_hooks(onMalloc, onFree);
}  // namespace

bool allocCountingActive() { return g_hooks_installed != 0; }

#else

bool allocCountingActive() { return true; }

#endif

}  // namespace fovea::test

#if !FOVEA_ALLOC_VIA_SANITIZER
// glibc's documented way to replace the allocator ("Replacing malloc" in its manual): the executable defines the
// malloc family and forwards to glibc's own entry points. Symbols in the executable interpose those of every
// shared library, so allocations inside OpenCV, libapriltag and libstdc++ (operator new) are seen too.
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* ptr, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
void __libc_free(void* ptr);

void* malloc(std::size_t size) {
  fovea::test::noteAllocation(size);
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  fovea::test::noteAllocation(count * size);
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, std::size_t size) {
  fovea::test::noteAllocation(size);
  return __libc_realloc(ptr, size);
}
void free(void* ptr) { __libc_free(ptr); }
void* memalign(std::size_t alignment, std::size_t size) {
  fovea::test::noteAllocation(size);
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) {
  fovea::test::noteAllocation(size);
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  if (alignment % sizeof(void*) != 0 || (alignment & (alignment - 1)) != 0) return 22;  // EINVAL
  fovea::test::noteAllocation(size);
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void* valloc(std::size_t size) {
  fovea::test::noteAllocation(size);
  return __libc_memalign(4096, size);
}
}
#endif
