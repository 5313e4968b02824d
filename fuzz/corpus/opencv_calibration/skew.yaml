%YAML:1.0
image_width: 64
image_height: 48
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: f
   data: [ 50., 1., 32., 0., 50., 24., 0., 0., 1. ]
distortion_coefficients: []
