eye_on_hand: false
robot_base_frame: panda_link0
robot_effector_frame: panda_hand
tracking_base_frame: camera_color_optical_frame
tracking_marker_frame: aruco_marker_frame
transformation:
  qw: 0.0
  qx: 0.7071067811865476
  qy: -0.7071067811865476
  qz: 0.0
  x: 0.52
  y: -0.18
  z: 0.91
