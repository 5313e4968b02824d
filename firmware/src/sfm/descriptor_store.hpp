// Every image's descriptors in an unlinked temporary file, read back per pair: what COLMAP keeps in its
// database. `fovea sfm` held them in memory (uint8, 384 KB per image at 3000 SIFT features: 15 MB on 40
// images), so the peak RSS grew with the image count; in the file they live in the kernel's page cache, which
// it can drop, and the process holds only the pair it is matching.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <mutex>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw::sfm {

class DescriptorStore {
 public:
  DescriptorStore() = default;
  DescriptorStore(DescriptorStore&& other) noexcept;
  DescriptorStore& operator=(DescriptorStore&& other) noexcept;
  DescriptorStore(const DescriptorStore&) = delete;
  DescriptorStore& operator=(const DescriptorStore&) = delete;
  ~DescriptorStore();

  /// Opens the file in $TMPDIR (else /tmp), already unlinked: nothing is left behind, whatever the exit.
  /// kIo naming the directory when it cannot be created.
  [[nodiscard]] static Expected<DescriptorStore> create(int images);

  /// Appends image `image`'s descriptors (one row per feature, continuous or not). Thread-safe. kIo (with the
  /// directory and errno: a full disk, say) when the write fails; kInvalidArgument for an unknown image.
  [[nodiscard]] Status put(int image, const cv::Mat& descriptors);

  /// Reads image `image`'s descriptors into `out` (reusing its storage when the size fits). Thread-safe.
  [[nodiscard]] Status get(int image, cv::Mat& out) const;

  [[nodiscard]] int rows(int image) const { return entries_[static_cast<std::size_t>(image)].rows; }
  [[nodiscard]] std::uint64_t bytes() const { return end_; }

 private:
  struct Entry {
    std::uint64_t offset = 0;
    int rows = 0, cols = 0, type = 0;
    bool stored = false;
  };
  int fd_ = -1;
  std::vector<Entry> entries_;
  std::uint64_t end_ = 0;
  mutable std::mutex mutex_;  // guards end_ and entries_ while images are put
};

}  // namespace fovea::fw::sfm
