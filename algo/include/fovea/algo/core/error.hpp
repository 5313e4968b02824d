// Error values for fovea: a code, a static message and a short formatted context, carried by std::expected.
#pragma once

#include <array>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <version>
#if defined(__cpp_lib_expected)
#include <expected>
#else
#include "fovea/algo/core/expected_polyfill.hpp"  // clang 14 + libstdc++ 12: the libFuzzer build
#endif
#include <string_view>

namespace fovea {

/// What kind of failure an Error reports. Codes are coarse; the message and context say the specifics.
enum class Errc : std::uint8_t {
  kInvalidArgument,  ///< a caller passed a value outside its documented domain
  kInvalidConfig,    ///< a configuration value is out of range or inconsistent
  kBadInput,         ///< data from outside (file, frame, network) is malformed
  kNotFound,         ///< a named thing (file, camera, tag, key) does not exist
  kCapacity,         ///< a fixed-capacity container or pool is full
  kDegenerate,       ///< a numeric problem has no stable solution (too few points, singular system)
  kNotConverged,     ///< an iterative method stopped before meeting its tolerance
  kIo,               ///< the operating system refused an operation (errno in the context)
  kDeviceLost,       ///< a camera or device disappeared
  kTimeout,          ///< nothing arrived within the allowed time
  kUnsupported,      ///< a format, mode or feature this build or device does not offer
  kState,            ///< an operation was called in the wrong state (not opened, already started)
};

/// Name of an error code, for messages ("invalid-config").
constexpr std::string_view errcName(Errc code) {
  switch (code) {
    case Errc::kInvalidArgument: return "invalid-argument";
    case Errc::kInvalidConfig: return "invalid-config";
    case Errc::kBadInput: return "bad-input";
    case Errc::kNotFound: return "not-found";
    case Errc::kCapacity: return "capacity";
    case Errc::kDegenerate: return "degenerate";
    case Errc::kNotConverged: return "not-converged";
    case Errc::kIo: return "io";
    case Errc::kDeviceLost: return "device-lost";
    case Errc::kTimeout: return "timeout";
    case Errc::kUnsupported: return "unsupported";
    case Errc::kState: return "state";
  }
  return "unknown";
}

/// An error value. `message` points at static storage (a literal), so copying an Error never allocates;
/// `context` holds the specifics (a file, a key, a value) formatted into a fixed buffer, truncated if long.
struct Error {
  static constexpr std::size_t kContextCapacity = 240;  // a file path, a JSON path and a value fit

  Errc code = Errc::kInvalidArgument;
  const char* message = "";
  std::array<char, kContextCapacity> context{};

  [[nodiscard]] std::string_view contextView() const { return std::string_view(context.data()); }
};

/// Makes an Error with a printf-style context. Never allocates; a context longer than the buffer is cut.
[[nodiscard]] inline Error makeError(Errc code, const char* message, const char* context_format = nullptr, ...)
    __attribute__((format(printf, 3, 4)));

inline Error makeError(Errc code, const char* message, const char* context_format, ...) {
  Error error;
  error.code = code;
  error.message = message;
  if (context_format != nullptr) {
    va_list args;
    va_start(args, context_format);
    std::vsnprintf(error.context.data(), error.context.size(), context_format, args);
    va_end(args);
  }
  return error;
}

/// A value or the reason there is none.
template <class T>
using Expected = std::expected<T, Error>;

/// Success or the reason for failure.
using Status = std::expected<void, Error>;

/// Shorthand for returning an error from a function that returns Expected or Status.
[[nodiscard]] inline std::unexpected<Error> fail(Errc code, const char* message) {
  return std::unexpected(makeError(code, message));
}

/// Formats "message (context)" into `out`, for the edges that print errors. Returns `out`'s view.
inline std::string_view describe(const Error& error, std::array<char, 320>& out) {
  if (error.context[0] != '\0') {
    std::snprintf(out.data(), out.size(), "%s (%s)", error.message, error.context.data());
  } else {
    std::snprintf(out.data(), out.size(), "%s", error.message);
  }
  return std::string_view(out.data());
}

}  // namespace fovea

/// Returns the error of an Expected/Status expression from the enclosing function, or goes on.
#define FOVEA_TRY(expr)                                                  \
  do {                                                                   \
    if (auto fovea_try_result_ = (expr); !fovea_try_result_) {           \
      return std::unexpected(std::move(fovea_try_result_).error());      \
    }                                                                    \
  } while (false)
