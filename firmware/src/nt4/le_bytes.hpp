// Little-endian byte packing over fixed buffers, for the wire formats that are not MessagePack: photon-serde's
// packed structs and PhotonVision's TSP datagrams. No allocation; overflow is reported, never written.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>

namespace fovea::fw::nt4 {

/// Little-endian writer over a fixed span (photon-serde packs every intrinsic little-endian).
class LeWriter {
 public:
  explicit LeWriter(std::span<std::uint8_t> out) : out_(out) {}
  template <class T>
  void put(T v) {
    if (overflow_ || sizeof(T) > out_.size() - size_) {
      overflow_ = true;
      return;
    }
    if constexpr (std::endian::native == std::endian::big) v = std::byteswap(v);
    std::memcpy(out_.data() + size_, &v, sizeof(T));
    size_ += sizeof(T);
  }
  void f64(double v) { put(std::bit_cast<std::uint64_t>(v)); }
  void f32(float v) { put(std::bit_cast<std::uint32_t>(v)); }
  void i64(std::int64_t v) { put(static_cast<std::uint64_t>(v)); }
  void i32(std::int32_t v) { put(static_cast<std::uint32_t>(v)); }
  void i16(std::int16_t v) { put(static_cast<std::uint16_t>(v)); }
  void i8(std::int8_t v) { put(static_cast<std::uint8_t>(v)); }
  [[nodiscard]] std::size_t size() const { return overflow_ ? 0 : size_; }

 private:
  std::span<std::uint8_t> out_;
  std::size_t size_ = 0;
  bool overflow_ = false;
};

/// Reads a little-endian integer from `in` (which has at least sizeof(T) bytes).
template <class T>
[[nodiscard]] T readLe(const std::uint8_t* in) {
  T v;
  std::memcpy(&v, in, sizeof v);
  if constexpr (std::endian::native == std::endian::big) v = std::byteswap(v);
  return v;
}

}  // namespace fovea::fw::nt4
