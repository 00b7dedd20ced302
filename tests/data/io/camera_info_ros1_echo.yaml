header: 
  seq: 42
  stamp: 
    secs: 1718000000
    nsecs: 500000000
  frame_id: "kinect_rgb_optical_frame"
height: 720
width: 1280
distortion_model: "plumb_bob"
D: [0.0, 0.0, 0.0, 0.0, 0.0]
K: [912.5, 0.0, 641.2, 0.0, 911.8, 362.7, 0.0, 0.0, 1.0]
R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
P: [912.5, 0.0, 641.2, 0.0, 0.0, 911.8, 362.7, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
binning_y: 0
roi: 
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: False
---
