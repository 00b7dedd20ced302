eye_on_hand: true
robot_base_frame: panda_link0
robot_effector_frame: panda_hand
tracking_base_frame: wrist_camera_optical_frame
tracking_marker_frame: aruco_marker_frame
transformation:
  qw: 0.7071067811865476
  qx: 0.0
  qy: 0.0
  qz: 0.7071067811865476
  x: 0.05
  y: -0.032
  z: 0.06
