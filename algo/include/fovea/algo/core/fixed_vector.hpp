// FixedVector: a vector whose capacity is fixed once at start-up; when full it refuses, counts, never grows.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <span>
#include <utility>

#include "fovea/algo/core/assert.hpp"

namespace fovea {

/// A contiguous container with a capacity chosen at run time (from the board file) and allocated once, in the
/// constructor. After that no member allocates: a push onto a full vector returns false (or nullptr) and
/// increments `dropped()`, so callers report drops instead of growing. Capacity is not a template parameter,
/// so code that takes a `FixedVector<T>&` is not stamped out per capacity. Move-only: copying would allocate.
template <class T>
class FixedVector {
 public:
  using value_type = T;
  using iterator = T*;
  using const_iterator = const T*;

  FixedVector() = default;
  explicit FixedVector(std::size_t capacity)
      : data_(capacity > 0 ? std::allocator<T>().allocate(capacity) : nullptr), capacity_(capacity) {}

  FixedVector(const FixedVector&) = delete;
  FixedVector& operator=(const FixedVector&) = delete;
  FixedVector(FixedVector&& other) noexcept { swap(other); }
  FixedVector& operator=(FixedVector&& other) noexcept {
    if (this != &other) {
      FixedVector gone(std::move(*this));
      swap(other);
    }
    return *this;
  }
  ~FixedVector() {
    clear();
    if (data_ != nullptr) std::allocator<T>().deallocate(data_, capacity_);
  }

  [[nodiscard]] std::size_t size() const { return size_; }
  [[nodiscard]] std::size_t capacity() const { return capacity_; }
  [[nodiscard]] bool empty() const { return size_ == 0; }
  [[nodiscard]] bool full() const { return size_ == capacity_; }
  /// Pushes refused because the vector was full, since construction or the last resetDropped().
  [[nodiscard]] std::uint64_t dropped() const { return dropped_; }
  void resetDropped() { dropped_ = 0; }

  /// Appends a copy of `value`; false (and one more drop) when full.
  bool push_back(const T& value) { return emplace_back(value) != nullptr; }
  bool push_back(T&& value) { return emplace_back(std::move(value)) != nullptr; }

  /// Constructs an element at the end; nullptr (and one more drop) when full.
  template <class... Args>
  T* emplace_back(Args&&... args) {
    if (size_ == capacity_) {
      ++dropped_;
      return nullptr;
    }
    T* slot = std::construct_at(data_ + size_, std::forward<Args>(args)...);
    ++size_;
    return slot;
  }

  void pop_back() {
    FOVEA_ASSERT(size_ > 0, "pop_back on an empty FixedVector");
    --size_;
    std::destroy_at(data_ + size_);
  }

  /// Removes the element at `index` by moving the last one into its place (order is not kept; O(1)).
  void eraseUnordered(std::size_t index) {
    FOVEA_ASSERT(index < size_, "eraseUnordered out of range");
    if (index + 1 != size_) data_[index] = std::move(data_[size_ - 1]);
    pop_back();
  }

  /// Shrinks to `count` elements (count <= size()).
  void truncate(std::size_t count) {
    FOVEA_ASSERT(count <= size_, "truncate cannot grow");
    while (size_ > count) pop_back();
  }

  void clear() { truncate(0); }

  [[nodiscard]] T& operator[](std::size_t index) {
    FOVEA_ASSERT(index < size_, "FixedVector index out of range");
    return data_[index];
  }
  [[nodiscard]] const T& operator[](std::size_t index) const {
    FOVEA_ASSERT(index < size_, "FixedVector index out of range");
    return data_[index];
  }
  [[nodiscard]] T& back() { return (*this)[size_ - 1]; }
  [[nodiscard]] const T& back() const { return (*this)[size_ - 1]; }

  [[nodiscard]] T* data() { return data_; }
  [[nodiscard]] const T* data() const { return data_; }
  [[nodiscard]] iterator begin() { return data_; }
  [[nodiscard]] iterator end() { return data_ + size_; }
  [[nodiscard]] const_iterator begin() const { return data_; }
  [[nodiscard]] const_iterator end() const { return data_ + size_; }
  [[nodiscard]] std::span<T> span() { return {data_, size_}; }
  [[nodiscard]] std::span<const T> span() const { return {data_, size_}; }

 private:
  void swap(FixedVector& other) noexcept {
    std::swap(data_, other.data_);
    std::swap(size_, other.size_);
    std::swap(capacity_, other.capacity_);
    std::swap(dropped_, other.dropped_);
  }

  T* data_ = nullptr;
  std::size_t size_ = 0;
  std::size_t capacity_ = 0;
  std::uint64_t dropped_ = 0;
};

}  // namespace fovea
