// ResultQueue: a bounded lock-free queue from a camera thread to the publisher; when full the oldest goes.
#pragma once

#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <type_traits>

namespace fovea {

/// A bounded queue of results from one producer (a camera thread) to one consumer (the publisher or logger).
/// A push never waits: when the queue is full it drops the oldest entry and counts it (the robot wants the
/// newest pose, not a backlog). Storage is allocated once in the constructor.
///
/// It is Vyukov's bounded queue (one sequence number per cell; a cell is owned by whoever moved its sequence):
/// the producer drops the oldest entry by dequeuing it itself, so producer and consumer never touch the same
/// cell at once, and copying a T needs no atomicity. In the rare case that the consumer is still copying the
/// very cell the producer needs, the new entry is dropped instead (counted as well); nobody ever spins.
template <class T>
class ResultQueue {
  static_assert(std::is_nothrow_copy_assignable_v<T>, "results are plain data");

 public:
  /// `capacity` is rounded up to a power of two (at least 2).
  explicit ResultQueue(std::size_t capacity)
      : capacity_(std::bit_ceil(capacity < 2 ? std::size_t{2} : capacity)),
        mask_(capacity_ - 1),
        cells_(std::make_unique<Cell[]>(capacity_)) {
    for (std::size_t i = 0; i < capacity_; ++i) cells_[i].sequence.store(i, std::memory_order_relaxed);
  }

  ResultQueue(const ResultQueue&) = delete;
  ResultQueue& operator=(const ResultQueue&) = delete;

  /// Enqueues `value`. Returns true when stored without dropping anything.
  bool push(const T& value) {
    if (tryEnqueue(value)) return true;
    T discarded;
    if (tryDequeue(discarded)) dropped_.fetch_add(1, std::memory_order_relaxed);
    if (tryEnqueue(value)) return false;
    dropped_.fetch_add(1, std::memory_order_relaxed);  // the consumer holds the cell: the new entry goes
    return false;
  }

  /// Dequeues the oldest entry into `out`; false when empty.
  bool pop(T& out) { return tryDequeue(out); }

  [[nodiscard]] std::size_t capacity() const { return capacity_; }
  /// Entries dropped because the queue was full.
  [[nodiscard]] std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }
  /// Approximate number of queued entries (exact when neither side is running).
  [[nodiscard]] std::size_t sizeApprox() const {
    const std::size_t tail = enqueue_pos_.load(std::memory_order_relaxed);
    const std::size_t head = dequeue_pos_.load(std::memory_order_relaxed);
    return tail >= head ? tail - head : 0;
  }

 private:
  struct Cell {
    std::atomic<std::size_t> sequence{0};
    T value{};
  };

  bool tryEnqueue(const T& value) {
    std::size_t pos = enqueue_pos_.load(std::memory_order_relaxed);
    for (;;) {
      Cell& cell = cells_[pos & mask_];
      const std::size_t seq = cell.sequence.load(std::memory_order_acquire);
      const auto diff = static_cast<std::ptrdiff_t>(seq) - static_cast<std::ptrdiff_t>(pos);
      if (diff == 0) {
        if (enqueue_pos_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) {
          cell.value = value;
          cell.sequence.store(pos + 1, std::memory_order_release);
          return true;
        }
      } else if (diff < 0) {
        return false;  // full, or the consumer still holds this cell
      } else {
        pos = enqueue_pos_.load(std::memory_order_relaxed);
      }
    }
  }

  bool tryDequeue(T& out) {
    std::size_t pos = dequeue_pos_.load(std::memory_order_relaxed);
    for (;;) {
      Cell& cell = cells_[pos & mask_];
      const std::size_t seq = cell.sequence.load(std::memory_order_acquire);
      const auto diff = static_cast<std::ptrdiff_t>(seq) - static_cast<std::ptrdiff_t>(pos + 1);
      if (diff == 0) {
        if (dequeue_pos_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) {
          out = cell.value;
          cell.sequence.store(pos + mask_ + 1, std::memory_order_release);
          return true;
        }
      } else if (diff < 0) {
        return false;  // empty
      } else {
        pos = dequeue_pos_.load(std::memory_order_relaxed);
      }
    }
  }

  std::size_t capacity_;
  std::size_t mask_;
  std::unique_ptr<Cell[]> cells_;
  alignas(64) std::atomic<std::size_t> enqueue_pos_{0};
  alignas(64) std::atomic<std::size_t> dequeue_pos_{0};
  alignas(64) std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace fovea
