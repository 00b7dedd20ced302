header:
  stamp:
    sec: 1718000000
    nanosec: 123456789
  frame_id: camera_color_optical_frame
height: 480
width: 848
distortion_model: rational_polynomial
d:
- 0.5
- -0.1
- 0.001
- -0.002
- 0.003
- 0.9
- -0.2
- 0.01
k:
- 425.7
- 0.0
- 422.3
- 0.0
- 424.9
- 241.6
- 0.0
- 0.0
- 1.0
r:
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
p:
- 425.7
- 0.0
- 422.3
- 0.0
- 0.0
- 424.9
- 241.6
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: false
---
