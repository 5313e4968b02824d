// Reading and writing camera calibrations: fovea's calibration JSON, and import of the files users already have
// (PhotonVision calibration JSON in its current and 2023 layouts, OpenCV YAML/XML as cv::FileStorage writes it).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::hal {

/// One calibration image and how it fared.
struct CalibrationViewRecord {
  std::string name;                  ///< the image's file name (or "view <n>" when the source has none)
  std::optional<double> rms_px;      ///< reprojection RMS over the view's corners, when known
  int corners = 0;                   ///< corners detected (0 when unknown)
  bool used = true;                  ///< whether the view entered the final calibration
  std::string reason;                ///< why a view was not used ("blurred", "partial board", ...)

  friend bool operator==(const CalibrationViewRecord&, const CalibrationViewRecord&) = default;
};

/// Where a calibration came from, so tools can say what they read.
enum class CalibrationSource { kFovea, kPhotonVision, kPhotonVision2023, kOpenCvYaml, kOpenCvXml };

/// Name of a source for messages ("photonvision-2023").
const char* calibrationSourceName(CalibrationSource source);

/// A calibration as a file holds it: the intrinsics and what is known about how they were made.
struct Calibration {
  geo::CameraIntrinsics intrinsics;
  std::optional<double> rms_px;              ///< overall reprojection RMS over all used corners
  std::vector<CalibrationViewRecord> views;  ///< per view, in the order of the images
  std::string date;                          ///< ISO 8601 date and time of the calibration, UTC ("" unknown)
  std::string camera;                        ///< camera identity (name, by-path or model; "" unknown)
  std::string board;                         ///< calibration target ("chessboard 10x10 inner, 0.0254 m")
  CalibrationSource source = CalibrationSource::kFovea;
};

/// Parses fovea's calibration JSON (docs/CALIBRATION.md): top-level `width`, `height`, `fx`, `fy`, `cx`, `cy`,
/// `model`, `distortion` (list, as long as the model's count), optional `rms_px`, `views`, `date`, `camera`,
/// `board`. kBadInput naming `origin` and the JSON path for missing or wrongly typed fields; kInvalidConfig
/// (with `origin`) when the values fail geo::validateIntrinsics.
[[nodiscard]] Expected<Calibration> parseFoveaCalibration(const json::Json& document, std::string_view origin);

/// Parses a PhotonVision calibration JSON: `resolution` {width, height}, `cameraIntrinsics.data` (row-major
/// 3x3, no skew), `distCoeffs.data` (0..14 coefficients, padded to the next OpenCV model). The 2023 layout keeps
/// the distortion under `cameraExtrinsics` instead; it is read from there when `distCoeffs` is absent.
/// `perViewErrors` or `observations` (with `reprojectionErrors`, `snapshotName` and
/// `includeObservationInCalibration`) become `views`; the overall RMS is computed from the observations'
/// per-corner errors when they are present. Errors as parseFoveaCalibration.
[[nodiscard]] Expected<Calibration> parsePhotonVisionCalibration(const json::Json& document,
                                                                 std::string_view origin);

/// Parses an OpenCV FileStorage calibration (YAML, or XML when the first non-blank character is '<'; the layout
/// of OpenCV's calibration samples) with fovea's own reader (opencv_storage.hpp), never OpenCV's:
/// `image_width`, `image_height` (whole numbers), `camera_matrix` (a 3x3 !!opencv-matrix, no skew, last row
/// 0 0 1), `distortion_coefficients` (an opencv-matrix of one row or column, or a plain list, 0 to 14 values),
/// optional `avg_reprojection_error` and `calibration_time`; other keys are parsed and ignored. Matrices of dt
/// `f` give the float's value, as OpenCV's reader does. `origin` names the text in errors. kBadInput, naming
/// `origin`, the line and what was wrong, when the text is over ocv::kMaxBytes, holds NUL, control bytes or
/// invalid UTF-8, is malformed, or a key is missing or malformed; kInvalidConfig when the values fail validation.
[[nodiscard]] Expected<Calibration> parseOpenCvCalibration(std::string_view text, std::string_view origin);

/// Reads the file at `path` (at most ocv::kMaxBytes) and parses it with parseOpenCvCalibration. kNotFound when the
/// file cannot be opened, kIo when it cannot be read, otherwise parseOpenCvCalibration's errors.
[[nodiscard]] Expected<Calibration> loadOpenCvCalibration(const std::string& path);

/// Loads any supported calibration: .yaml/.yml/.xml through loadOpenCvCalibration; JSON with
/// `cameraIntrinsics` at the top as PhotonVision's, with `fx`, `width` or `format` as fovea's (kBadInput naming
/// the file when it is neither).
[[nodiscard]] Expected<Calibration> loadCalibration(const std::string& path);

/// fovea's calibration JSON for `calibration` (the inverse of parseFoveaCalibration: values round-trip exactly).
[[nodiscard]] json::Json calibrationToJson(const Calibration& calibration);

/// Writes calibrationToJson to `path` (kIo naming the file when it cannot be written).
[[nodiscard]] Status writeCalibration(const std::string& path, const Calibration& calibration);

}  // namespace fovea::hal
