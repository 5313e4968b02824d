// MJPG decode speed: 1280x720 camera frames to grey and to BGR with fovea's TurboJPEG decoder (into preallocated
// planes) against cv::imdecode, in the same run on the same frames. Usage: fovea_mjpg_bench [--quick]
// Frames: real field photos from ../shared/data (pv-2024-field) when present, else synthetic ones, scaled to
// 1280x720 and compressed 4:2:2 at quality 85 as UVC cameras send MJPG.
#include <sys/resource.h>
#include <turbojpeg.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "bench_stats.hpp"
#include "fovea/hal/decode/mjpeg_decoder.hpp"

// glibc's documented malloc replacement: counts every allocation, libjpeg-turbo's and OpenCV's included.
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void __libc_free(void* p);
}
namespace {
std::size_t g_allocs = 0;
}
extern "C" {
void* malloc(std::size_t size) {
  ++g_allocs;
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  ++g_allocs;
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  ++g_allocs;
  return __libc_realloc(p, size);
}
void free(void* p) { __libc_free(p); }
}

namespace {

using Clock = std::chrono::steady_clock;
constexpr int kW = 1280, kH = 720;

using fovea::bench::median;
using fovea::bench::spread;

std::vector<unsigned char> compress(const cv::Mat& bgr) {
  tjhandle handle = tjInitCompress();
  unsigned char* out = nullptr;
  unsigned long size = 0;
  tjCompress2(handle, bgr.data, bgr.cols, static_cast<int>(bgr.step), bgr.rows, TJPF_BGR, &out, &size, TJSAMP_422, 85,
              0);
  std::vector<unsigned char> jpeg(out, out + size);
  tjFree(out);
  tjDestroy(handle);
  return jpeg;
}

std::vector<std::vector<unsigned char>> makeFrames(int& real) {
  std::vector<std::vector<unsigned char>> frames;
  const char* env = std::getenv("FOVEA_DATA");
  // The data folder beside the checkout (../shared/data, as the tests find it), or $FOVEA_DATA.
  const std::filesystem::path data = env != nullptr ? std::filesystem::path(env)
                                                    : std::filesystem::path(__FILE__).parent_path() / "../../shared/data";
  const std::filesystem::path dir = data / "pv-2024-field";
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.path().extension() == ".jpg" || entry.path().extension() == ".png") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    if (frames.size() >= 8) break;
    cv::Mat image = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (image.empty()) continue;
    cv::Mat scaled;
    cv::resize(image, scaled, cv::Size(kW, kH), 0, 0, cv::INTER_AREA);
    frames.push_back(compress(scaled));
  }
  real = static_cast<int>(frames.size());
  cv::RNG rng(7);
  while (frames.size() < 4) {
    cv::Mat synth(kH, kW, CV_8UC3);
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        synth.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(x * 255 / kW), static_cast<uchar>(y * 255 / kH), 90);
      }
    }
    cv::Mat noise(kH, kW, CV_8UC3);
    rng.fill(noise, cv::RNG::NORMAL, 0, 12);
    synth += noise;
    for (int i = 0; i < 40; ++i) {
      cv::rectangle(synth, cv::Rect(rng.uniform(0, kW - 100), rng.uniform(0, kH - 100), 80, 80),
                    cv::Scalar(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255)), -1);
    }
    frames.push_back(compress(synth));
  }
  return frames;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const int runs = quick ? 3 : 15;
  cv::setNumThreads(1);
  int real = 0;
  const auto frames = makeFrames(real);
  std::size_t total_bytes = 0;
  for (const auto& f : frames) total_bytes += f.size();

  auto decoder = fovea::hal::decode::MjpegDecoder::create();
  if (!decoder) {
    std::fprintf(stderr, "mjpg bench: %s\n", decoder.error().message);
    return 1;
  }
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kW) * kH);
  std::vector<fovea::Bgr8> bgr(static_cast<std::size_t>(kW) * kH);

  for (const bool colour : {false, true}) {
    std::vector<double> fovea_ms, cv_ms;
    std::size_t fovea_allocs = 0, cv_allocs = 0, calls = 0;
    for (int run = -1; run < runs; ++run) {  // run -1 warms caches and the decoder up
      for (const auto& jpeg : frames) {
        double f_ms = 0, c_ms = 0;
        std::size_t f_allocs = 0, c_allocs = 0;
        auto runFovea = [&]() -> bool {
          const std::size_t a0 = g_allocs;
          const auto t0 = Clock::now();
          const fovea::Status ok =
              colour ? decoder->decodeBgr(jpeg, fovea::MutableBgrView(bgr.data(), kW, kH))
                     : decoder->decodeGray(jpeg, fovea::MutableGrayView(gray.data(), kW, kH));
          f_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
          f_allocs = g_allocs - a0;
          if (!ok) std::fprintf(stderr, "mjpg bench: %s\n", ok.error().message);
          return ok.has_value();
        };
        auto runOpenCv = [&]() -> bool {
          const std::size_t a0 = g_allocs;
          const auto t0 = Clock::now();
          const cv::Mat decoded = cv::imdecode(cv::Mat(1, static_cast<int>(jpeg.size()), CV_8UC1,
                                                       const_cast<unsigned char*>(jpeg.data())),
                                               colour ? cv::IMREAD_COLOR : cv::IMREAD_GRAYSCALE);
          c_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
          c_allocs = g_allocs - a0;
          if (decoded.cols != kW || decoded.rows != kH) std::fprintf(stderr, "mjpg bench: cv::imdecode failed\n");
          return decoded.cols == kW && decoded.rows == kH;
        };
        // Alternate which side goes first, so neither always runs on caches the other warmed or thrashed.
        const bool ok = (run % 2 == 0) ? (runFovea() && runOpenCv()) : (runOpenCv() && runFovea());
        if (!ok) return 1;
        if (run < 0) continue;
        fovea_ms.push_back(f_ms);
        cv_ms.push_back(c_ms);
        fovea_allocs += f_allocs;
        cv_allocs += c_allocs;
        ++calls;
      }
    }
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    const double fm = median(fovea_ms), cm = median(cv_ms);
    // Minima too: on a shared machine the median carries other processes' load, the minimum far less.
    const double fmin = *std::min_element(fovea_ms.begin(), fovea_ms.end());
    const double cmin = *std::min_element(cv_ms.begin(), cv_ms.end());
    std::printf(
        "{\"name\": \"mjpg.%s.1280x720\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"cv::imdecode(%s), cv::setNumThreads(1)\", "
        "\"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, \"allocs_per_frame\": %.1f, "
        "\"baseline_allocs_per_frame\": %.1f, \"fovea_min_ms\": %.3f, \"baseline_min_ms\": %.3f, \"runs\": %d, \"frames\": %zu, \"inputs\": \"%d pv-2024-field photos + "
        "%zu synthetic frames scaled to 1280x720, TurboJPEG 4:2:2 q85 (%.0f kB mean), libjpeg %s (arena memory, no allocation) into a "
        "preallocated plane\", \"quick\": %s}\n",
        colour ? "bgr" : "gray", fm, spread(fovea_ms), colour ? "IMREAD_COLOR" : "IMREAD_GRAYSCALE", cm, cm / fm, ru.ru_maxrss / 1024.0,
        calls ? double(fovea_allocs) / calls : 0.0, calls ? double(cv_allocs) / calls : 0.0, fmin, cmin, runs, frames.size(), real,
        frames.size() - real, total_bytes / 1024.0 / frames.size(), colour ? "JCS_EXT_BGR" : "JCS_GRAYSCALE (luma only)",
        quick ? "true" : "false");
  }
  return 0;
}
