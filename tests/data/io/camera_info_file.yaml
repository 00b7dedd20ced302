# camera_calibration_parsers file layout (as written by camera_calibration / camera_info_manager)
image_width: 640
image_height: 480
camera_name: d435_color
camera_matrix:
  rows: 3
  cols: 3
  data: [615.3, 0, 321.1, 0, 617.9, 238.4, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.11, -0.25, 0.0012, -0.0021, 0.05]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [615.3, 0, 321.1, 0, 0, 617.9, 238.4, 0, 0, 0, 1, 0]
