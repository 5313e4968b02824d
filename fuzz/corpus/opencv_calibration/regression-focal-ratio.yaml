%YAML:1.0
---
calibuation_time: "2026-12-12 13:00:04"
image_width: 1820
image_height: 730
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1001.5, 0., 640.25, 0., .001175, 360.125, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 0.1, -0.2, 1.0e-03, 2.0e-03, 0.06 ]
aAvg_reprojection_error: 0.42
