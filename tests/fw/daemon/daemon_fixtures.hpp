// Boards and log helpers shared by the daemon tests.
#pragma once

#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <string>

#include "fovea/fw/board.hpp"

namespace fovea::test {

/// A board of small (64x48, 100 fps) cameras running the tags pipeline, one per name.
inline fw::Board smallBoard(const char* board_name, std::initializer_list<const char*> cameras) {
  fw::Board board;
  board.name = board_name;
  board.origin = std::string("builtin:") + board_name;
  board.layout = "builtin:2024-crescendo";
  for (const char* name : cameras) {
    fw::BoardCamera cam;
    cam.name = name;
    cam.backend = "sim";
    cam.width_px = 64;
    cam.height_px = 48;
    cam.fps = 100;
    cam.hfov_deg = 70;
    cam.pipelines = {"tags"};
    board.cameras.push_back(cam);
  }
  return board;
}

inline std::size_t countLines(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) ++n;
  return n;
}

}  // namespace fovea::test
