// SlotQueue: a bounded queue of fixed-size byte slots allocated once, handed between two threads, drop-oldest.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <span>

#include "fovea/algo/core/assert.hpp"
#include <atomic>
#include <mutex>

namespace fovea {

/// `capacity` slots of `slot_bytes` bytes each, allocated once. A producer fills a free slot and publishes it;
/// the consumer reads the oldest published slot and frees it. Ownership of a slot moves with its index, so the two
/// threads never touch one slot's bytes at the same time and the bytes need no atomicity. When no slot is free the
/// producer takes back the oldest published one (the result the robot no longer needs) and counts a drop. Used
/// where the result's size is known only at start-up (the sum of a camera's pipelines' snapshot sizes).
///
/// The index bookkeeping is under a mutex held for a few loads and stores (never while bytes are copied), so a
/// push never waits longer than the other side's bookkeeping. An earlier lock-free version moved indices through
/// two Vyukov queues and could lose an index when a push met a cell still being dequeued; this one is simple
/// enough to be obviously right.
class SlotQueue {
 public:
  SlotQueue(std::size_t capacity, std::size_t slot_bytes)
      : capacity_(capacity < 1 ? 1 : capacity),
        slot_bytes_(roundUp(slot_bytes < 1 ? 1 : slot_bytes)),
        storage_(new (std::align_val_t{alignof(std::max_align_t)}) std::byte[capacity_ * slot_bytes_]),
        free_(std::make_unique<std::uint32_t[]>(capacity_)),
        published_(std::make_unique<std::uint32_t[]>(capacity_)) {
    for (std::uint32_t i = 0; i < capacity_; ++i) free_[i] = i;
    free_count_ = capacity_;
  }
  ~SlotQueue() { ::operator delete[](storage_, std::align_val_t{alignof(std::max_align_t)}); }
  SlotQueue(const SlotQueue&) = delete;
  SlotQueue& operator=(const SlotQueue&) = delete;

  [[nodiscard]] std::size_t capacity() const { return capacity_; }
  [[nodiscard]] std::size_t slotBytes() const { return slot_bytes_; }
  [[nodiscard]] std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

  /// Producer: a slot to fill, taking back the oldest published one when none is free (a counted drop).
  /// Returns -1 only when the consumer holds every slot (then the new result is the one dropped, counted).
  [[nodiscard]] int acquire() {
    std::lock_guard lock(mutex_);
    if (free_count_ > 0) return static_cast<int>(free_[--free_count_]);
    dropped_.fetch_add(1, std::memory_order_relaxed);
    if (published_count_ > 0) return static_cast<int>(popPublished());
    return -1;
  }
  /// Producer: hands a filled slot to the consumer.
  void publish(int slot) {
    std::lock_guard lock(mutex_);
    FOVEA_ASSERT(published_count_ < capacity_, "SlotQueue published more slots than it has");
    published_[(published_head_ + published_count_) % capacity_] = static_cast<std::uint32_t>(slot);
    ++published_count_;
  }

  /// Consumer: the oldest published slot, or -1 when none.
  [[nodiscard]] int next() {
    std::lock_guard lock(mutex_);
    return published_count_ > 0 ? static_cast<int>(popPublished()) : -1;
  }
  /// Consumer: gives a read slot back.
  void recycle(int slot) {
    std::lock_guard lock(mutex_);
    FOVEA_ASSERT(free_count_ < capacity_, "SlotQueue freed more slots than it has");
    free_[free_count_++] = static_cast<std::uint32_t>(slot);
  }

  [[nodiscard]] std::span<std::byte> bytes(int slot) {
    return {storage_ + static_cast<std::size_t>(slot) * slot_bytes_, slot_bytes_};
  }

 private:
  static std::size_t roundUp(std::size_t n) {
    constexpr std::size_t a = alignof(std::max_align_t);
    return (n + a - 1) / a * a;
  }
  std::uint32_t popPublished() {
    const std::uint32_t index = published_[published_head_];
    published_head_ = (published_head_ + 1) % capacity_;
    --published_count_;
    return index;
  }

  std::size_t capacity_;
  std::size_t slot_bytes_;
  std::byte* storage_;
  std::mutex mutex_;
  std::unique_ptr<std::uint32_t[]> free_;       // stack of free indices
  std::size_t free_count_ = 0;
  std::unique_ptr<std::uint32_t[]> published_;  // ring of published indices, oldest at published_head_
  std::size_t published_head_ = 0;
  std::size_t published_count_ = 0;
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace fovea
