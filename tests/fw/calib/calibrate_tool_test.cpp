// Tests of `fovea calibrate`'s engine on rendered boards with known cameras: detection accuracy (chessboard and
// ChArUco), view rejection reasons, bad input, the report files, and live capture from a hal::Camera.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "../../../firmware/src/calib/calibrate_tool.hpp"

namespace fs = std::filesystem;
using namespace fovea::fw::calib;

namespace {

// The true camera of the synthetic views: 640x480, no distortion.
constexpr double kF = 600, kCx = 319.5, kCy = 239.5;
constexpr int kW = 640, kH = 480;
constexpr int kSquarePx = 26;  // texture pixels per square, about the size a square has in the views

BoardSpec chessboard() {
  BoardSpec b;
  b.pattern = Pattern::kChessboard;
  b.cols = 9;
  b.rows = 6;
  b.square_m = 0.03;
  return b;
}

// Texture of a chessboard with cols x rows inner corners and a one-square white margin.
cv::Mat chessTexture(const BoardSpec& b) {
  const int m = kSquarePx;
  cv::Mat t(2 * m + (b.rows + 1) * kSquarePx, 2 * m + (b.cols + 1) * kSquarePx, CV_8UC1, cv::Scalar(230));
  for (int r = 0; r <= b.rows; ++r) {
    for (int c = 0; c <= b.cols; ++c) {
      if ((r + c) % 2 == 0) cv::rectangle(t, cv::Rect(m + c * kSquarePx, m + r * kSquarePx, kSquarePx, kSquarePx), 25, -1);
    }
  }
  return t;
}

// Board point (metres) -> texture pixel: corner (c, r) sits on the edge between texture pixels, at
// m + (c + 1) * s - 0.5 with pixel centres at integers.
cv::Matx33d textureFromBoard(const BoardSpec& b) {
  const double s = kSquarePx / b.square_m, o = 2.0 * kSquarePx - 0.5;
  return {s, 0, o, 0, s, o, 0, 0, 1};
}

// Image from board homography K [r1 r2 t] for the board pose (Rodrigues rvec, tvec in metres).
cv::Matx33d imageFromBoard(const cv::Vec3d& rvec, const cv::Vec3d& tvec) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  const cv::Matx33d K(kF, 0, kCx, 0, kF, kCy, 0, 0, 1);
  const cv::Matx33d Rt(R(0, 0), R(0, 1), tvec[0], R(1, 0), R(1, 1), tvec[1], R(2, 0), R(2, 1), tvec[2]);
  return K * Rt;
}

cv::Mat render(const cv::Mat& texture, const cv::Matx33d& image_from_texture) {
  cv::Mat out;
  cv::warpPerspective(texture, out, cv::Mat(image_from_texture), cv::Size(kW, kH), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(110));
  return out;
}

// Eight views of the chessboard: tilted up to ~30 degrees, spread over the image.
std::vector<std::pair<cv::Vec3d, cv::Vec3d>> poses() {
  return {{{0.0, 0.0, 0.0}, {-0.12, -0.08, 0.7}},  {{0.45, 0.0, 0.0}, {-0.20, -0.05, 0.65}},
          {{-0.4, 0.1, 0.0}, {0.0, -0.12, 0.75}},  {{0.0, 0.5, 0.1}, {-0.05, -0.1, 0.7}},
          {{0.1, -0.45, 0.0}, {-0.25, -0.02, 0.8}}, {{0.35, 0.35, 0.2}, {-0.15, -0.15, 0.7}},
          {{-0.3, -0.3, -0.1}, {-0.1, 0.0, 0.75}},  {{0.2, -0.2, 0.3}, {-0.05, -0.18, 0.8}}};
}

std::vector<cv::Mat> chessViews() {
  const BoardSpec b = chessboard();
  const cv::Mat texture = chessTexture(b);
  std::vector<cv::Mat> views;
  for (const auto& [r, t] : poses()) views.push_back(render(texture, imageFromBoard(r, t) * textureFromBoard(b).inv()));
  return views;
}

// A ViewSource over images in memory.
class MemorySource final : public ViewSource {
 public:
  explicit MemorySource(std::vector<cv::Mat> images) : images_(std::move(images)) {}
  fovea::Expected<std::optional<SourceImage>> next() override {
    if (next_ >= images_.size()) return std::optional<SourceImage>{};
    SourceImage s;
    s.name = "mem" + std::to_string(next_);
    s.gray = images_[next_++];
    return std::optional<SourceImage>(std::move(s));
  }

 private:
  std::vector<cv::Mat> images_;
  std::size_t next_ = 0;
};

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("fovea_calib_tool_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

std::string errorText(const fovea::Error& e) { return std::string(e.message) + " | " + std::string(e.contextView()); }

// A camera that shows each of `images` for `repeat` frames, as gray frames from its own buffer.
class ImageCamera final : public fovea::hal::Camera {
 public:
  ImageCamera(std::vector<cv::Mat> images, int repeat) : images_(std::move(images)), repeat_(repeat) {}
  [[nodiscard]] std::string_view name() const override { return "images"; }
  [[nodiscard]] fovea::Status open() override { return {}; }
  [[nodiscard]] fovea::Status start() override { return {}; }
  [[nodiscard]] fovea::Expected<fovea::hal::FrameLease> acquire(int) override {
    const std::size_t index = frame_ / static_cast<std::size_t>(repeat_);
    if (index >= images_.size()) return fovea::fail(fovea::Errc::kDeviceLost, "out of images");
    const cv::Mat& m = images_[index];
    fovea::hal::Frame f;
    f.planes = fovea::grayPlanes(fovea::GrayView(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)));
    f.info.sequence = frame_++;
    ++stats_.frames;
    return fovea::hal::FrameLease(this, 0, f);
  }
  void stop() override {}
  void close() override {}
  [[nodiscard]] fovea::hal::CameraStats stats() const override { return stats_; }

 protected:
  void releaseSlot(int) override {}

 private:
  std::vector<cv::Mat> images_;
  int repeat_;
  std::size_t frame_ = 0;
  fovea::hal::CameraStats stats_{};
};

}  // namespace

TEST_CASE("Chessboard corners are found to a tenth of a pixel on a rendered view", "[fw][calib]") {
  const BoardSpec b = chessboard();
  auto detector = BoardDetector::create(b);
  REQUIRE(detector.has_value());
  const auto [rvec, tvec] = poses()[1];
  const cv::Matx33d H = imageFromBoard(rvec, tvec);
  const cv::Mat image = render(chessTexture(b), H * textureFromBoard(b).inv());
  const Detection d = detector->detect(image);
  REQUIRE(d.usable);
  REQUIRE(d.image.size() == 54);
  double worst = 0;
  for (std::size_t i = 0; i < d.image.size(); ++i) {
    const cv::Vec3d p = H * cv::Vec3d(d.object[i].x, d.object[i].y, 1);
    worst = std::max(worst, std::hypot(d.image[i].x - p[0] / p[2], d.image[i].y - p[1] / p[2]));
  }
  // Truth is the homography of the rendering; bilinear warping of a tilted view and cornerSubPix agree to
  // 0.13 px at the worst corner (measured), so 0.2 px.
  CHECK(worst < 0.2);
  CHECK(d.edge_width_px < 3.0);
}

TEST_CASE("ChArUco corners are found and consistent with the board geometry", "[fw][calib]") {
  BoardSpec b;
  b.pattern = Pattern::kCharuco;
  b.cols = 8;
  b.rows = 8;
  b.square_m = 0.0254;
  b.marker_m = 0.01905;
  b.dictionary = "DICT_4X4_1000";
  auto detector = BoardDetector::create(b);
  REQUIRE(detector.has_value());
  auto board = cv::aruco::CharucoBoard::create(8, 8, 0.0254F, 0.01905F,
                                               cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_1000));
  cv::Mat texture;
  board->draw(cv::Size(8 * 40 + 80, 8 * 40 + 80), texture, 40, 1);
  // A mild perspective: shrink to ~ 0.9 scale, shift, tilt.
  const cv::Matx33d H(0.9, 0.05, 90, -0.03, 0.88, 40, 0.00008, 0.00005, 1);
  const cv::Mat image = render(texture, H);
  const Detection d = detector->detect(image);
  REQUIRE(d.usable);
  CHECK(d.image.size() == 49);
  // Board points -> image must be one homography: ids map to the right board corners (a wrong id is off by a
  // square, ~36 px). interpolateCornersCharuco's refinement leaves 0.41 px at the worst corner (measured): 0.5 px.
  std::vector<cv::Point2f> board_xy;
  for (const auto& p : d.object) board_xy.emplace_back(p.x, p.y);
  const cv::Mat G = cv::findHomography(board_xy, d.image, 0);
  REQUIRE_FALSE(G.empty());
  std::vector<cv::Point2f> mapped;
  cv::perspectiveTransform(board_xy, mapped, G);
  double worst = 0;
  for (std::size_t i = 0; i < mapped.size(); ++i) worst = std::max(worst, static_cast<double>(cv::norm(mapped[i] - d.image[i])));
  CHECK(worst < 0.5);

  // Half the board cut away: a partial view, rejected with its count.
  cv::Mat half = image.clone();
  half(cv::Rect(0, 0, kW, 230)).setTo(110);
  const Detection p = detector->detect(half);
  CHECK_FALSE(p.usable);
  CHECK_THAT(p.reason, Catch::Matchers::Contains("partial board"));
}

TEST_CASE("A folder of rendered views calibrates to the true camera and reports bad files", "[fw][calib][slow]") {
  TempDir dir;
  const auto views = chessViews();
  for (std::size_t i = 0; i < views.size(); ++i) {
    REQUIRE(cv::imwrite((dir.path / ("view" + std::to_string(i) + ".png")).string(), views[i]));
  }
  std::ofstream(dir.path / "view8.png") << "not a png";
  cv::Mat blurred;
  cv::GaussianBlur(views[0], blurred, cv::Size(0, 0), 4.0);
  REQUIRE(cv::imwrite((dir.path / "view9.png").string(), blurred));
  REQUIRE(cv::imwrite((dir.path / "view10.png").string(), cv::Mat(kH, kW, CV_8UC1, cv::Scalar(90))));

  auto source = FolderSource::open(dir.path.string());
  REQUIRE(source.has_value());
  CHECK((*source)->size() == 11);
  CalibrateRequest request;
  request.board = chessboard();
  auto detector = BoardDetector::create(request.board);
  REQUIRE(detector.has_value());
  auto o = runCalibration(**source, *detector, request);
  if (!o) FAIL(errorText(o.error()));
  REQUIRE(o->views.size() == 11);
  // Natural order: view8, view9, view10 after view7.
  CHECK(o->views[8].reason == "unreadable image: not an image (PNG, JPEG, PGM or PPM)");
  CHECK_THAT(o->views[9].reason, Catch::Matchers::Contains("blurred"));
  CHECK_THAT(o->views[10].reason, Catch::Matchers::Contains("board not found"));
  CHECK(o->result.used_views == 8);
  const auto& k = o->result.intrinsics;
  // Ground truth is the rendering camera; 8 noise-free views recover it to well under 0.5 %.
  CHECK(std::abs(k.fx - kF) < 0.005 * kF);
  CHECK(std::abs(k.fy - kF) < 0.005 * kF);
  CHECK(std::abs(k.cx - kCx) < 2.0);
  CHECK(std::abs(k.cy - kCy) < 2.0);
  CHECK(o->result.rms_px < 0.1);
  REQUIRE(o->calibration.views.size() == 11);
  CHECK_FALSE(o->calibration.views[9].used);

  // The report: table, JSON and a PNG of the image size.
  REQUIRE(writeReport((dir.path / "report").string(), *o).has_value());
  CHECK(fs::exists(dir.path / "report" / "views.csv"));
  CHECK(fs::exists(dir.path / "report" / "report.json"));
  const cv::Mat png = cv::imread((dir.path / "report" / "coverage.png").string());
  CHECK(png.cols == kW);
  CHECK(png.rows == kH);
  CHECK_THAT(viewTable(*o), Catch::Matchers::Contains("view9.png"));
}

TEST_CASE("Bad calibration input gets a clear message", "[fw][calib]") {
  CalibrateRequest request;
  request.board = chessboard();
  auto detector = BoardDetector::create(request.board);
  REQUIRE(detector.has_value());
  {
    MemorySource blank({cv::Mat(kH, kW, CV_8UC1, cv::Scalar(100)), cv::Mat(kH, kW, CV_8UC1, cv::Scalar(150))});
    auto o = runCalibration(blank, *detector, request);
    REQUIRE_FALSE(o.has_value());
    CHECK(o.error().code == fovea::Errc::kNotFound);
    CHECK_THAT(errorText(o.error()), Catch::Matchers::Contains("the board was never found"));
  }
  const auto views = chessViews();
  {
    MemorySource few({views[0], views[1], views[2]});
    auto o = runCalibration(few, *detector, request);
    REQUIRE_FALSE(o.has_value());
    CHECK_THAT(errorText(o.error()), Catch::Matchers::Contains("too few usable views"));
    CHECK_THAT(errorText(o.error()), Catch::Matchers::Contains("3 of 3"));
  }
  {
    cv::Mat small;
    cv::resize(views[1], small, cv::Size(320, 240));
    MemorySource mixed({views[0], small});
    auto o = runCalibration(mixed, *detector, request);
    REQUIRE_FALSE(o.has_value());
    CHECK_THAT(errorText(o.error()), Catch::Matchers::Contains("mem1 is 320x240, mem0 was 640x480"));
  }
  auto missing = FolderSource::open("/nonexistent/fovea/folder");
  REQUIRE_FALSE(missing.has_value());
  CHECK_THAT(errorText(missing.error()), Catch::Matchers::Contains("/nonexistent/fovea/folder"));
  CHECK_FALSE(BoardDetector::create({Pattern::kCharuco, 8, 8, 0.0254, 0.03, "DICT_4X4_1000"}).has_value());
  CHECK_FALSE(BoardDetector::create({Pattern::kCharuco, 8, 8, 0.0254, 0.019, "DICT_9X9"}).has_value());
  CHECK_FALSE(BoardDetector::create({Pattern::kChessboard, 1, 8, 0.0254, 0, ""}).has_value());
}

TEST_CASE("Live capture takes each steady new board position once from a camera", "[fw][calib][slow]") {
  const auto views = chessViews();
  // Each view held for 4 frames, then the next; with 2 still frames needed, each is captured on its 3rd frame
  // (the first frame of a view moved). Few frames keep the test lean under qemu.
  ImageCamera camera(views, 4);
  auto detector = BoardDetector::create(chessboard());
  REQUIRE(detector.has_value());
  fovea::calib::CapturePolicyConfig policy;
  policy.steady_frames = 2;
  policy.new_position = 0.01;  // every rendered pose counts as new; novelty itself is tested in algo/calib
  policy.new_size = 0.01;
  policy.new_tilt = 0.01;
  CameraSource source(camera, *detector, policy, kW, kH, static_cast<int>(views.size()));
  CalibrateRequest request;
  request.board = chessboard();
  auto o = runCalibration(source, *detector, request);
  if (!o) FAIL(errorText(o.error()));
  CHECK(o->views.size() == views.size());
  CHECK(o->views[0].name == "live-001");
  CHECK(o->result.used_views == static_cast<int>(views.size()));
  CHECK(std::abs(o->result.intrinsics.fx - kF) < 0.005 * kF);
  CHECK(source.framesSeen() == static_cast<int>(views.size() - 1) * 4 + 3);
}
