# The default simulated rig: a 720x480 camera at 29.97 fps (like a DV camcorder) looking along +z
# at a face about 0.55 m away, with two mirrors beside and in front of the face that each show a
# side view of it. Camera optical frame: x right, y down, z forward; metres.
camera:
  frame_id: camera_optical_frame
  width: 720
  height: 480
  fps: 29.97
  # fx 0 cx; 0 fy cy; 0 0 1 (pixels). Pixel centres are integers.
  K: [560.0, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0]
  distortion_model: plumb_bob
  # k1 k2 p1 p2 k3: a mild barrel distortion like a camcorder's wide end.
  D: [-0.06, 0.02, 0.0005, -0.0003, 0.0]
mirrors:
  # Plane n.X + d = 0, unit normal n facing the camera and the face; a width x height rectangle
  # about centre with its height edges along the camera's y axis.
  left:
    normal: [0.994427700126074, 0.0, -0.10542081967983043]
    distance: 0.19495151071131417
    centre: [-0.16, 0.0, 0.34]
    width: 0.22
    height: 0.30
  right:
    normal: [-0.994427700126074, 0.0, -0.10542081967983043]
    distance: 0.19495151071131417
    centre: [0.16, 0.0, 0.34]
    width: 0.22
    height: 0.30
views:
  # Image regions [x_min, y_min, x_max, y_max] in pixels holding each view. The left mirror's
  # rectangle appears at x < 177, the right one's at x > 543, the frontal face (head turned and
  # moved to the limits) within 237..481: the borders lie in the dark gaps between the views.
  frontal: [210.0, 0.0, 510.0, 480.0]
  left: [0.0, 0.0, 210.0, 480.0]
  right: [510.0, 0.0, 720.0, 480.0]
face_box:
  # Where markers can be (camera frame, metres): the simulated face (head centre at z = 0.55 m)
  # with its full range of motion (head +-25 deg, +-30 mm, expressions), plus 3 cm.
  min: [-0.15, -0.18, 0.38]
  max: [0.15, 0.17, 0.66]
