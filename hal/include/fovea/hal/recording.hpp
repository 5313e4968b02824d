// The recording directory format (docs/RECORDING.md): camera.json, frames.csv, frames/; reading and writing.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::hal {

/// A recording's camera.json: who the camera is, its calibration at the recorded size and its mounting.
struct RecordingCamera {
  std::string name = "camera";
  geo::CameraIntrinsics intrinsics;
  geo::Pose3d T_robot_camera;    ///< robot <- OpenCV camera frame
  bool has_mounting = false;     ///< false: neither T_robot_camera nor mount was given (identity assumed)
  double fps = 30;
  PixelFormat pixel_format = PixelFormat::kBgr8;  ///< kBgr8 or kGray8
  /// The WPILib-style mounting (metres, degrees) when it was given; written for people to read.
  bool has_mount_rpy = false;
  double mount[6] = {0, 0, 0, 0, 0, 0};  ///< x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg
};

/// One line of frames.csv.
struct RecordingFrame {
  std::int64_t index = 0;
  std::int64_t capture_us = 0;
  std::string file;             ///< relative to the recording directory
  std::int32_t exposure_us = 0; ///< 0 when unknown
  float gain = 0.0F;            ///< 0 when unknown
  /// The robot's gyro heading at this frame (WPILib field frame, CCW positive, degrees), when the recorder had
  /// one: what the robot publishes as robot_orientation_set's yaw; `fovea replay` hands it to the pipelines.
  std::optional<double> robot_yaw_deg = std::nullopt;
};

/// A transform as JSON: {"t": [x, y, z], "q": [w, x, y, z]} with w >= 0.
[[nodiscard]] json::Json poseToJson(const geo::Pose3d& T);
/// Reads a transform at `where` (an object with t and q); a zero or non-finite quaternion is an error.
[[nodiscard]] Expected<geo::Pose3d> poseFromJson(const json::Where& where);

/// Name of a distortion model as camera.json writes it ("none", "radtan5", ...).
[[nodiscard]] std::string_view distortionModelName(geo::DistortionModel model);

/// Parses a camera.json document (errors name `origin` and the JSON path). Also accepts fovea's calibration
/// JSON (the same top-level intrinsic keys; `name` then defaults to "camera").
[[nodiscard]] Expected<RecordingCamera> parseCameraJson(const json::Json& document, std::string_view origin);
/// Reads camera.json from `path`.
[[nodiscard]] Expected<RecordingCamera> readCameraJson(const std::string& path);
/// camera.json's document for `camera`.
[[nodiscard]] json::Json cameraToJson(const RecordingCamera& camera);

/// Parses frames.csv text (errors name "<origin>:<line>" and the field).
[[nodiscard]] Expected<std::vector<RecordingFrame>> parseFramesCsv(std::string_view text, std::string_view origin);
/// Reads frames.csv from `path`.
[[nodiscard]] Expected<std::vector<RecordingFrame>> readFramesCsv(const std::string& path);

/// Writes text to a file, replacing it (kIo naming the file on failure).
[[nodiscard]] Status writeTextFile(const std::string& path, std::string_view text);

/// Writes a recording directory: camera.json at open(), then one image and one frames.csv line per frame.
/// Images are JPEG (quality `jpeg_quality`, to mimic MJPG cameras) or PNG.
class RecordingWriter {
 public:
  enum class ImageFormat : std::uint8_t { kJpeg, kPng };

  /// Creates `dir` and `dir/frames`, writes camera.json and the frames.csv header.
  [[nodiscard]] Status open(const std::string& dir, const RecordingCamera& camera, ImageFormat format,
                            int jpeg_quality = 90);
  /// The relative file name frame `index` will have ("frames/000012.jpg").
  [[nodiscard]] std::string frameFile(std::int64_t index) const;
  /// Writes the image of one frame and buffers its frames.csv line (lines are written in index order at close).
  /// Safe to call from several threads for different frames.
  [[nodiscard]] Status writeImage(std::int64_t index, BgrView image) const;
  [[nodiscard]] Status writeImage(std::int64_t index, GrayView image) const;
  /// Adds the frames.csv line of a frame whose image was written.
  void addFrame(const RecordingFrame& frame);
  /// Writes frames.csv (sorted by index).
  [[nodiscard]] Status close();
  [[nodiscard]] const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  ImageFormat format_ = ImageFormat::kJpeg;
  int jpeg_quality_ = 90;
  std::vector<RecordingFrame> frames_;
};

}  // namespace fovea::hal
