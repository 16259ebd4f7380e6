%YAML 1.0
---
# Marker colour classes of the default rig (fluorescent pigments under UV lamps), in the order of
# the class numbers used everywhere (Blob2D.colour_class, marker layouts, the simulator's
# sim::kClassRgb). Each class lists colour samples as (r, g, b); they are normalised to unit length
# on load, so only the hue matters. Learn them from footage with `rosrun mirror_mocap train_colours`.
classes:
  - name: "pink"
    samples:
      - [1.00, 0.38, 0.80]
  - name: "cyan_green"
    samples:
      - [0.30, 1.00, 0.75]
  - name: "dark_blue"
    samples:
      - [0.25, 0.35, 1.00]
  - name: "purple"
    samples:
      - [0.72, 0.36, 1.00]
