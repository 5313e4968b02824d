// A minimal std::expected for compilers whose library hides <expected>: clang 14 with libstdc++ 12 (the
// libFuzzer build), where <expected> needs concepts support clang 14 does not advertise. GCC 12 builds never
// include this file. It covers what fovea uses: construction from a value or std::unexpected, has_value, bool,
// *, ->, value(), error(), value_or, and expected<void, E>.
#pragma once

#include <exception>
#include <new>
#include <type_traits>
#include <utility>

namespace std {  // NOLINT(cert-dcl58-cpp): only when the standard library leaves std::expected undefined

template <class E>
class unexpected {
 public:
  constexpr explicit unexpected(const E& e) : error_(e) {}
  constexpr explicit unexpected(E&& e) : error_(std::move(e)) {}
  constexpr const E& error() const& noexcept { return error_; }
  constexpr E& error() & noexcept { return error_; }
  constexpr E&& error() && noexcept { return std::move(error_); }

 private:
  E error_;
};
template <class E>
unexpected(E) -> unexpected<E>;

class bad_expected_access_base : public exception {
 public:
  const char* what() const noexcept override { return "bad expected access"; }
};
template <class E>
class bad_expected_access : public bad_expected_access_base {};

template <class T, class E>
class expected {
 public:
  using value_type = T;
  using error_type = E;

  constexpr expected() : has_(true) { new (&value_) T(); }
  constexpr expected(const T& v) : has_(true) { new (&value_) T(v); }        // NOLINT: implicit as in std
  constexpr expected(T&& v) : has_(true) { new (&value_) T(std::move(v)); }  // NOLINT
  template <class U>
    requires(std::is_constructible_v<T, U&&> && !std::is_same_v<std::remove_cvref_t<U>, expected> &&
             !std::is_same_v<std::remove_cvref_t<U>, T>)
  constexpr expected(U&& v) : has_(true) {  // NOLINT
    new (&value_) T(std::forward<U>(v));
  }
  template <class G>
  constexpr expected(const unexpected<G>& u) : has_(false) {  // NOLINT
    new (&error_) E(u.error());
  }
  template <class G>
  constexpr expected(unexpected<G>&& u) : has_(false) {  // NOLINT
    new (&error_) E(std::move(u).error());
  }
  expected(const expected& o) : has_(o.has_) {
    if (has_) new (&value_) T(o.value_); else new (&error_) E(o.error_);
  }
  expected(expected&& o) noexcept : has_(o.has_) {
    if (has_) new (&value_) T(std::move(o.value_)); else new (&error_) E(std::move(o.error_));
  }
  expected& operator=(const expected& o) {
    if (this != &o) { destroy(); new (this) expected(o); }
    return *this;
  }
  expected& operator=(expected&& o) noexcept {
    if (this != &o) { destroy(); new (this) expected(std::move(o)); }
    return *this;
  }
  ~expected() { destroy(); }

  constexpr bool has_value() const noexcept { return has_; }
  constexpr explicit operator bool() const noexcept { return has_; }
  constexpr T& operator*() & { return value_; }
  constexpr const T& operator*() const& { return value_; }
  constexpr T&& operator*() && { return std::move(value_); }
  constexpr T* operator->() { return &value_; }
  constexpr const T* operator->() const { return &value_; }
  constexpr T& value() & { check(); return value_; }
  constexpr const T& value() const& { check(); return value_; }
  constexpr T&& value() && { check(); return std::move(value_); }
  constexpr E& error() & { return error_; }
  constexpr const E& error() const& { return error_; }
  constexpr E&& error() && { return std::move(error_); }
  template <class U>
  constexpr T value_or(U&& fallback) const& { return has_ ? value_ : static_cast<T>(std::forward<U>(fallback)); }

 private:
  void check() const { if (!has_) throw bad_expected_access<E>(); }
  void destroy() {
    if (has_) value_.~T(); else error_.~E();
  }
  bool has_;
  union {
    T value_;
    E error_;
  };
};

template <class E>
class expected<void, E> {
 public:
  using value_type = void;
  using error_type = E;
  constexpr expected() : has_(true) {}
  template <class G>
  constexpr expected(const unexpected<G>& u) : has_(false), error_(u.error()) {}  // NOLINT
  template <class G>
  constexpr expected(unexpected<G>&& u) : has_(false), error_(std::move(u).error()) {}  // NOLINT
  constexpr bool has_value() const noexcept { return has_; }
  constexpr explicit operator bool() const noexcept { return has_; }
  constexpr void value() const { if (!has_) throw bad_expected_access<E>(); }
  constexpr void operator*() const noexcept {}
  constexpr E& error() & { return error_; }
  constexpr const E& error() const& { return error_; }
  constexpr E&& error() && { return std::move(error_); }

 private:
  bool has_;
  E error_{};
};

}  // namespace std
