# A ROS camera_info calibration file (camera_calibration's format, ROS 1 spelling) of a
# 1920x1080 camera: a Sony IMX290 sensor (2.9 um pixels) behind an 8 mm lens with
# visible barrel distortion. The values are an example written for servocell (a
# plausible calibration of that sensor and lens), not a calibration of a real unit.
# fx = 8 mm / 2.9 um = 2758.6 px; the principal point is off the image centre by a few
# pixels, as a real calibration finds it.
image_width: 1920
image_height: 1080
camera_name: imx290_8mm
camera_matrix:
  rows: 3
  cols: 3
  data: [2758.6, 0.0, 963.5, 0.0, 2758.6, 541.25, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.185, 0.11, 0.0004, -0.0002, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [2758.6, 0.0, 963.5, 0.0, 0.0, 2758.6, 541.25, 0.0, 0.0, 0.0, 1.0, 0.0]
