# A ROS 1 camera_calibration result (camera_info YAML): a wide-angle 1280 x 1024
# camera (fx = 380 px: 118.6 deg horizontally) with mild barrel distortion.
image_width: 1280
image_height: 1024
camera_name: wide_left
camera_matrix:
  rows: 3
  cols: 3
  data: [380.25, 0, 641.5, 0, 380.75, 510.25, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.052, 0.0041, 0.0007, -0.0004, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [380.25, 0, 641.5, 0, 0, 380.75, 510.25, 0, 0, 0, 1, 0]
