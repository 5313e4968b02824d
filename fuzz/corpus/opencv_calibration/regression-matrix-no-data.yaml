%YAML:1.0
---
calibration_time: "2026-12-12 13:00:00"
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1000.5, 0., 640.25, 0., 1001.75, 360.125, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   : [ 5.1, -0.2, 1.0e-03, 2.0e-03, 0.03 ]
avg_reprojectionﬂerror: 0.42
