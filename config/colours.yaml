# Marker colour classes of the default rig (fluorescent pigments under UV lamps), in the order of
# the class numbers used everywhere (Blob2D.colour_class, marker layouts, the simulator's
# sim::kClassRgb). Each class lists colour samples as (r, g, b), normalised to unit length on load
# (only the hue matters). Per class: its pigment colour, then that colour as it looks on a marker's
# rim, blended over dim UV-lit skin (about (30, 28, 27)) at 60, 35 and 20 % coverage, so that rim
# pixels keep their marker's class. Learn samples from footage with `rosrun mirror_mocap train_colours`.
classes:
  - name: "pink"
    samples:
      - [0.749, 0.284, 0.599]    # pigment
      - [0.738, 0.315, 0.597]
      - [0.723, 0.355, 0.593]
      - [0.702, 0.404, 0.586]
  - name: "cyan_green"
    samples:
      - [0.233, 0.778, 0.583]    # pigment
      - [0.275, 0.763, 0.585]
      - [0.331, 0.740, 0.585]
      - [0.397, 0.709, 0.583]
  - name: "dark_blue"
    samples:
      - [0.230, 0.322, 0.919]    # pigment
      - [0.281, 0.358, 0.891]
      - [0.347, 0.404, 0.846]
      - [0.420, 0.453, 0.786]
  - name: "purple"
    samples:
      - [0.561, 0.280, 0.779]    # pigment
      - [0.570, 0.313, 0.760]
      - [0.581, 0.356, 0.732]
      - [0.591, 0.406, 0.697]
