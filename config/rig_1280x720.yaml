# The 1280x720 variant of rig.yaml: an HD camera at 29.97 fps (like a DV camcorder) looking along +z
# at a face about 0.55 m away, with two mirrors beside and in front of the face that each show a
# side view of it. Camera optical frame: x right, y down, z forward; metres.
camera:
  frame_id: camera_optical_frame
  width: 1280
  height: 720
  fps: 29.97
  # fx 0 cx; 0 fy cy; 0 0 1 (pixels). Pixel centres are integers.
  K: [840.0, 0.0, 639.5, 0.0, 840.0, 359.5, 0.0, 0.0, 1.0]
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
  # rectangle appears at x < 366, the right one's at x > 915, the frontal face (head turned and
  # moved to the limits) within 455..822: the borders lie in the gaps between the views.
  frontal: [390.0, 0.0, 890.0, 720.0]
  left: [0.0, 0.0, 390.0, 720.0]
  right: [890.0, 0.0, 1280.0, 720.0]
face_box:
  # Where markers can be (camera frame, metres): the simulated face (head centre at z = 0.55 m)
  # with its full range of motion (head +-25 deg, +-30 mm, expressions), plus 3 cm.
  min: [-0.15, -0.18, 0.38]
  max: [0.15, 0.17, 0.66]
