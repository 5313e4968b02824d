// SlotQueue: a bounded queue of fixed-size byte slots allocated once, handed between two threads, drop-oldest.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <span>

#include "fovea/algo/core/result_queue.hpp"

namespace fovea {

/// `capacity` slots of `slot_bytes` bytes each, allocated once. A producer fills a free slot and publishes it;
/// the consumer reads the oldest published slot and frees it. Ownership of a slot moves with its index through
/// two ResultQueues (free and published), so the two threads never touch one slot at the same time and a slot's
/// bytes need no atomicity. When no slot is free the producer takes back the oldest published one (the result
/// the robot no longer needs) and counts a drop. Used where the result's size is known only at start-up (the
/// sum of a camera's pipelines' snapshot sizes), which a typed queue cannot express.
class SlotQueue {
 public:
  SlotQueue(std::size_t capacity, std::size_t slot_bytes)
      : capacity_(capacity < 1 ? 1 : capacity),
        slot_bytes_(roundUp(slot_bytes < 1 ? 1 : slot_bytes)),
        storage_(new (std::align_val_t{alignof(std::max_align_t)}) std::byte[capacity_ * slot_bytes_]),
        free_(capacity_),
        published_(capacity_) {
    for (std::uint32_t i = 0; i < capacity_; ++i) free_.push(i);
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
    std::uint32_t index = 0;
    if (free_.pop(index)) return static_cast<int>(index);
    if (published_.pop(index)) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return static_cast<int>(index);
    }
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return -1;
  }
  /// Producer: hands a filled slot to the consumer.
  void publish(int slot) { published_.push(static_cast<std::uint32_t>(slot)); }

  /// Consumer: the oldest published slot, or -1 when none.
  [[nodiscard]] int next() {
    std::uint32_t index = 0;
    return published_.pop(index) ? static_cast<int>(index) : -1;
  }
  /// Consumer: gives a read slot back.
  void recycle(int slot) { free_.push(static_cast<std::uint32_t>(slot)); }

  [[nodiscard]] std::span<std::byte> bytes(int slot) {
    return {storage_ + static_cast<std::size_t>(slot) * slot_bytes_, slot_bytes_};
  }

 private:
  static std::size_t roundUp(std::size_t n) {
    constexpr std::size_t a = alignof(std::max_align_t);
    return (n + a - 1) / a * a;
  }

  std::size_t capacity_;
  std::size_t slot_bytes_;
  std::byte* storage_;
  // Each holds at most capacity_ indices, so a push never has to drop (ResultQueue rounds up to a power of 2).
  ResultQueue<std::uint32_t> free_;
  ResultQueue<std::uint32_t> published_;
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace fovea
