<?xml version="1.0"?>
<opencv_storage>
<calibration_time>"Sat Dec 12 23:59:00 2026"</calibration_time>
<nframes>3</nframes>
<image_width>1600</image_width>
<image_height>1200</image_height>
<board_width>9</board_width>
<board_height>6</board_height>
<square_size>2.5000000000000001e-02</square_size>
<aspectRatio>1.</aspectRatio>
<!-- flags: +fix_aspectRatio +fix_principal_point -->
<flags>6</flags>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.2345678901234567e+03 0. 7.9950000000000000e+02 0.
    1.2345678901234567e+03 5.9925000000000000e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>8</cols>
  <dt>d</dt>
  <data>
    -2.5000000000000000e-01 1.2500000000000000e-01
    1.0000000000000000e-04 -2.0000000000000001e-04
    6.2500000000000000e-02 1.0000000000000000e-02
    -2.0000000000000000e-02 3.5000000000000001e-03</data></distortion_coefficients>
<avg_reprojection_error>2.7182818284590449e-01</avg_reprojection_error>
<per_view_reprojection_errors type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    2.8802044829353690e-01 3.9320604567512801e-01 8.5789944246913608e-02</data></per_view_reprojection_errors>
<extrinsic_parameters type_id="opencv-matrix">
  <rows>3</rows>
  <cols>6</cols>
  <dt>d</dt>
  <data>
    2.3105663744286411e+00 -1.0490187485142155e+00
    -2.4981865187173122e+00 -1.9685988986408878e+00
    -9.7653550423930424e-01 1.0960963086391193e+00
    -1.4060350779763182e+00 -5.0081773557354536e-01
    -7.7279817328493783e-01 -1.3782088837891568e+00
    -1.5307391061257034e+00 6.0547839531999059e-01
    -2.9852491355065389e+00 -2.0227137648213058e+00
    1.1704811881894346e+00 -2.1174435957486195e+00
    -1.2659205115016126e+00 2.5142601334002612e+00</data></extrinsic_parameters>
<image_points type_id="opencv-matrix">
  <rows>3</rows>
  <cols>4</cols>
  <dt>"2f"</dt>
  <data>
    6.28709106e+02 5.17568970e+01 8.71924561e+02 1.49121240e+03
    4.86018311e+02 8.58297791e+02 8.86508789e+01 1.01202148e+03
    1.47085132e+03 9.06072510e+02 2.73302429e+02 3.43878174e+00
    1.24196826e+03 9.67544983e+02 1.30719067e+03 1.04928125e+03
    7.11164307e+02 4.36566528e+02 1.71171448e+02 1.15683008e+03
    6.94834290e+02 5.12000244e+02 8.30617249e+02 1.30223169e+03</data></image_points>
</opencv_storage>
