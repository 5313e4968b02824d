// What a libcamera camera is asked for: plain data, shared by fovea and the fovea_libcamera module.
#pragma once

#include <string>

namespace fovea::hal::libcam {

struct LibcameraConfig {
  std::string name{};       ///< the board's name for the camera
  std::string camera_id{};  ///< libcamera's id ("/base/axi/pcie@120000/rp1/i2c@88000/imx296@1a"); empty: the first
  std::string pixel_format = "YUV420";  ///< libcamera name: R8 (grey), YUYV, NV12, YUV420, RGB888 (B,G,R in memory)
  int width_px = 1280;
  int height_px = 720;
  double fps = 0;             ///< 0: the sensor's default rate; else FrameDurationLimits fixed at 1/fps
  int buffer_count = 4;       ///< requests and buffers; each request is reused for the camera's life
  int exposure_us = 0;        ///< 0: auto exposure (AeEnable); else manual ExposureTime
  float analogue_gain = 0.0F; ///< 0: left to the AGC; else AnalogueGain
};

}  // namespace fovea::hal::libcam
