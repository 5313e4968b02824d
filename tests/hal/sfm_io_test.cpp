// Tests for fovea/hal/sfm_io.hpp: COLMAP text model and TUM round trips, PLY header, malformed files named by
// line, and the Middlebury and Strecha truth loaders on the real sets (consistency checks from their SOURCE.md).
#include "fovea/hal/sfm_io.hpp"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "support/data.hpp"

using fovea::hal::SfmModel;

namespace {

std::filesystem::path tempDir(const char* name) {
  const auto dir = std::filesystem::temp_directory_path() / ("fovea_sfm_io_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

SfmModel sampleModel() {
  SfmModel m;
  m.cameras.push_back({1, "PINHOLE", 640, 480, {500.5, 501.25, 320.0, 240.0}});
  for (std::uint32_t i = 1; i <= 3; ++i) {
    fovea::hal::SfmImage im;
    im.id = i;
    im.camera_id = 1;
    im.name = i == 2 ? "sub dir/img 2.png" : "img" + std::to_string(i) + ".png";
    im.T_camera_world = fovea::geo::Pose3d::fromRotationVector(Eigen::Vector3d(0.1 * i, -0.2, 0.3), Eigen::Vector3d(i, 2, 3));
    if (i != 3) {  // image 3 has no keypoints: an empty second line
      im.points2d_px = {{10.5, 20.25}, {30, 40}};
      im.point3d_ids = {1, -1};
    }
    m.images.push_back(im);
  }
  m.points.push_back({1, Eigen::Vector3d(0.1, 0.2, 5.0), {255, 0, 7}, 0.42, {{1, 0}, {2, 0}}});
  return m;
}

// Overwrites `file` in the model folder `dir` with `text` and checks that reading the model fails with
// kBadInput naming "file:line".
void requireBadLine(const std::filesystem::path& dir, const char* file, const char* text, int line) {
  {
    std::ofstream out(dir / file);
    out << text;
  }
  const auto r = fovea::hal::readColmapText(dir);
  REQUIRE_FALSE(r.has_value());
  REQUIRE(r.error().code == fovea::Errc::kBadInput);
  const std::string where = std::string(file) + ":" + std::to_string(line);
  REQUIRE(std::string(r.error().contextView()).find(where) != std::string::npos);
}

}  // namespace

TEST_CASE("COLMAP text model round trip", "[hal][sfm]") {
  const auto dir = tempDir("colmap");
  SfmModel m = sampleModel();
  // Numbers that need all 17 digits, a tiny one and a huge one: written as "%.17g" writes them, read back equal.
  m.points[0].p_world = Eigen::Vector3d(1.0 / 3.0, -2.5e-17, 6.02214076e23);
  REQUIRE(fovea::hal::writeColmapText(m, dir).has_value());
  {
    std::ifstream in(dir / "points3D.txt");
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    char expected[96];
    std::snprintf(expected, sizeof expected, " %.17g %.17g %.17g ", m.points[0].p_world.x(), m.points[0].p_world.y(),
                  m.points[0].p_world.z());
    INFO(text);
    REQUIRE(text.find(expected) != std::string::npos);
  }
  const auto back = fovea::hal::readColmapText(dir);
  REQUIRE(back.has_value());
  REQUIRE(back->cameras.size() == 1);
  REQUIRE(back->cameras[0].params == m.cameras[0].params);
  REQUIRE(back->images.size() == 3);
  for (std::size_t i = 0; i < 3; ++i) {
    REQUIRE(back->images[i].name == m.images[i].name);
    REQUIRE((back->images[i].T_camera_world.matrix() - m.images[i].T_camera_world.matrix()).norm() < 1e-12);
    REQUIRE(back->images[i].point3d_ids == m.images[i].point3d_ids);
  }
  REQUIRE(back->images[0].points2d_px[0] == m.images[0].points2d_px[0]);
  REQUIRE(back->points.size() == 1);
  REQUIRE(back->points[0].rgb == m.points[0].rgb);
  REQUIRE(back->points[0].track.size() == 2);
  REQUIRE(back->points[0].p_world == m.points[0].p_world);
  std::filesystem::remove_all(dir);
}

TEST_CASE("COLMAP files hold COLMAP's pixel coordinates (the top-left pixel's centre at 0.5)", "[hal][sfm]") {
  const auto dir = tempDir("convention");
  REQUIRE(fovea::hal::writeColmapText(sampleModel(), dir).has_value());
  auto slurp = [](const std::filesystem::path& path) {
    std::ifstream in(path);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  // fovea's principal point (320, 240) and keypoints (10.5, 20.25), (30, 40) are COLMAP's +0.5.
  REQUIRE(slurp(dir / "cameras.txt").find("\n1 PINHOLE 640 480 500.5 501.25 320.5 240.5\n") != std::string::npos);
  REQUIRE(slurp(dir / "images.txt").find("\n11 20.75 1 30.5 40.5 -1\n") != std::string::npos);
  // A model as COLMAP writes it: the one-focal models hold cx at index 1; a model COLMAP does not have keeps
  // its parameters.
  {
    std::ofstream out(dir / "cameras.txt");
    out << "1 SIMPLE_RADIAL 640 480 500 320.5 240.5 0.01\n2 SOMETHING_ELSE 640 480 1 2 3\n";
  }
  const auto back = fovea::hal::readColmapText(dir);
  REQUIRE(back.has_value());
  REQUIRE(back->cameras[0].params == std::vector<double>{500, 320, 240, 0.01});
  REQUIRE(back->cameras[1].params == std::vector<double>{1, 2, 3});
  REQUIRE(back->images[0].points2d_px[0] == Eigen::Vector2d(10.5, 20.25));
  // A COLMAP model with another parameter count is malformed, named by file and line.
  requireBadLine(dir, "cameras.txt", "# header\n1 PINHOLE 640 480 500 500 320\n", 2);
  // fovea writes only COLMAP's models, with their parameter counts, and then nothing at all.
  std::filesystem::remove_all(dir);
  SfmModel odd = sampleModel();
  odd.cameras[0].model = "SOMETHING_ELSE";
  const auto refused = fovea::hal::writeColmapText(odd, dir);
  REQUIRE_FALSE(refused.has_value());
  REQUIRE(refused.error().code == fovea::Errc::kInvalidArgument);
  REQUIRE_FALSE(std::filesystem::exists(dir / "cameras.txt"));
  odd.cameras[0].model = "PINHOLE";
  odd.cameras[0].params.pop_back();
  REQUIRE(fovea::hal::writeColmapText(odd, dir).error().code == fovea::Errc::kInvalidArgument);
  std::filesystem::remove_all(dir);
}

TEST_CASE("malformed COLMAP files are reported with file and line", "[hal][sfm]") {
  const auto dir = tempDir("bad");
  REQUIRE(fovea::hal::writeColmapText(sampleModel(), dir).has_value());
  requireBadLine(dir, "points3D.txt", "# header\n1 0.1 0.2 nan 1 2 3 0.5\n", 2);
  std::filesystem::remove(dir / "cameras.txt");
  REQUIRE(fovea::hal::readColmapText(dir).error().code == fovea::Errc::kNotFound);
  std::filesystem::remove_all(dir);
}

TEST_CASE("TUM trajectory round trip and PLY header", "[hal][sfm]") {
  const auto dir = tempDir("tum");
  std::vector<fovea::hal::TumPose> poses;
  for (int i = 0; i < 4; ++i) {
    poses.push_back({0.5 * i, fovea::geo::Pose3d::fromRotationVector(Eigen::Vector3d(0, 0.2 * i, 0.1), Eigen::Vector3d(i, -i, 0.5))});
  }
  REQUIRE(fovea::hal::writeTum(dir / "t.tum", poses).has_value());
  const auto back = fovea::hal::readTum(dir / "t.tum");
  REQUIRE(back.has_value());
  REQUIRE(back->size() == 4);
  for (int i = 0; i < 4; ++i) {
    REQUIRE((*back)[i].timestamp_s == poses[i].timestamp_s);
    REQUIRE(((*back)[i].T_world_camera.matrix() - poses[i].T_world_camera.matrix()).norm() < 1e-12);
  }
  {
    std::ofstream out(dir / "bad.tum");
    out << "0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0\n";
  }
  const auto bad = fovea::hal::readTum(dir / "bad.tum");
  REQUIRE(bad.error().code == fovea::Errc::kBadInput);
  REQUIRE(std::string(bad.error().contextView()).find("bad.tum:2") != std::string::npos);
  REQUIRE(fovea::hal::writePly(dir / "p.ply", sampleModel()).has_value());
  std::ifstream ply(dir / "p.ply");
  std::string all((std::istreambuf_iterator<char>(ply)), std::istreambuf_iterator<char>());
  REQUIRE(all.rfind("ply\nformat ascii 1.0\n", 0) == 0);
  REQUIRE(all.find("element vertex 1\n") != std::string::npos);
  REQUIRE(all.find(" 255 0 7\n") != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Middlebury templeSparseRing truth loads and is consistent", "[hal][sfm][data]") {
  FOVEA_REQUIRE_DATA(par, "middlebury-templeSparseRing/templeSR_par.txt");
  const auto cams = fovea::hal::loadMiddleburyTruth(par);
  REQUIRE(cams.has_value());
  REQUIRE(cams->size() == 16);
  REQUIRE((*cams)[0].name == "templeSR0001.png");
  // SOURCE.md: K for all views fx 1520.4, fy 1525.9, cx 302.32, cy 246.87; the bounding-box centre lies
  // ~0.56-0.57 m in front of views 1-6 and projects inside the 640x480 image.
  const Eigen::Vector3d centre = 0.5 * (Eigen::Vector3d(-0.073568, 0.021728, -0.012445) +
                                        Eigen::Vector3d(0.028855, 0.181892, 0.062736));
  for (const auto& c : *cams) {
    REQUIRE(c.fx_px == 1520.4);
    REQUIRE(c.cy_px == 246.87);
    const Eigen::Vector3d p = c.T_camera_world * centre;
    REQUIRE(p.z() > 0.4);
    REQUIRE(p.z() < 0.7);
    const double u = c.fx_px * p.x() / p.z() + c.cx_px;
    const double v = c.fy_px * p.y() / p.z() + c.cy_px;
    REQUIRE(u > 0);
    REQUIRE(u < 640);
    REQUIRE(v > 0);
    REQUIRE(v < 480);
  }
}

TEST_CASE("Strecha fountain-P11 truth loads and the optical axes converge", "[hal][sfm][data]") {
  FOVEA_REQUIRE_DATA(dir, "strecha-fountain-P11/gt_dense_cameras");
  const auto cams = fovea::hal::loadStrechaTruth(dir);
  REQUIRE(cams.has_value());
  REQUIRE(cams->size() == 11);
  REQUIRE((*cams)[0].name == "0000.jpg");
  REQUIRE((*cams)[0].width_px == 3072);
  // SOURCE.md: with R's third column as the optical axis, the axes converge to within ~0.2-0.6 m. Check that
  // every axis passes within 1.5 m of the point nearest to all axes, at positive depth.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& c : *cams) {
    const Eigen::Vector3d C = -(c.T_camera_world.R.transpose() * c.T_camera_world.t);
    const Eigen::Vector3d d = c.T_camera_world.R.row(2).transpose();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * C;
  }
  const Eigen::Vector3d X = A.ldlt().solve(b);
  for (const auto& c : *cams) {
    const Eigen::Vector3d p = c.T_camera_world * X;
    REQUIRE(p.z() > 2.0);
    REQUIRE(std::hypot(p.x(), p.y()) < 1.5);
  }
}
