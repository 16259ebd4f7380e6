# Landmark table of the simulator's face model (see README.md beside this file).
# Vertex numbers are 0-based indices into canonical_face_model.obj (= MediaPipe face-mesh landmark
# numbers). Mesh axes: x = the person's left, y up, z out of the face; units cm.
mesh_file: canonical_face_model.obj
mesh_units_m: 0.01
# The head centre (origin of the head frame) in mesh coordinates: midway between the ears at
# the height of the upper tragus, 1 cm behind it.
head_centre: [0.0, 0.5, -3.5]

# The 7 rigid head markers: places that do not move with expressions, spread in width, height
# and depth so that a rigid fit to them is well conditioned.
head_markers:
  - {name: head_nasion, vertex: 168}
  - {name: head_nose_column, vertex: 197}
  - {name: head_forehead_centre, vertex: 151}
  - {name: head_forehead_left, vertex: 332}
  - {name: head_forehead_right, vertex: 103}
  - {name: head_temple_left, vertex: 368}
  - {name: head_temple_right, vertex: 139}

# Anatomical points the built-in expression fields are defined from.
anatomy:
  nose_tip: 1
  nasion: 168
  mouth_corner_left: 291
  mouth_corner_right: 61
  upper_lip: 0
  lower_lip: 17
  lip_inner_upper: 13
  lip_inner_lower: 14
  chin: 152
  brow_left: 334
  brow_right: 105
  upper_eyelid_left: 386
  upper_eyelid_right: 159
  cheek_left: 425
  cheek_right: 205
  cheekbone_left: 280
  cheekbone_right: 50
  ear_left: 454
  ear_right: 234

# Eye contours (both eyes) and the inner lip contour: triangles with all corners on one contour
# span an opening (not skin); markers keep clear of these lines.
eye_contours: [33, 7, 163, 144, 145, 153, 154, 155, 133, 246, 161, 160, 159, 158, 157, 173,
               263, 249, 390, 373, 374, 380, 381, 382, 362, 466, 388, 387, 386, 385, 384, 398]
inner_lips: [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308, 191, 80, 81, 82, 13, 312, 311, 310, 415]

# AnimFace (Bournemouth) marker name -> mesh vertex. Derived by fitting the first sample of
# JawMoCap.csv to the mesh with a similarity transform (scale 0.873, starting from anatomical
# correspondences: nasion, nose tip, eye corners, mouth corners, lips, chin) and iterating
# "nearest mesh vertex to each fitted marker" (ICP) 5 times; the comment after each entry is
# that marker's distance from its vertex after the fit (overall RMS 0.72 cm). Left = the
# person's left (+x in the mesh).
animface:
  ForeHead_M: 10   # 0.70 cm
  ForeHead_L: 333   # 0.76 cm
  ForeHead_R: 67   # 0.73 cm
  Leyebrow_M: 334   # 0.64 cm
  Leyebrow_Inside: 336   # 0.44 cm
  Leyebrow_Outside: 353   # 0.58 cm
  Eyebrow_Center: 9   # 0.28 cm
  Reyebrow_M: 105   # 0.34 cm
  Reyebrow_Inside: 107   # 0.66 cm
  Reyebrow_Outside: 70   # 0.83 cm
  NoseTop: 197   # 0.62 cm
  NoseHead: 4   # 0.74 cm
  NoseHead_L: 331   # 0.29 cm
  NoseHead_R: 129   # 0.46 cm
  Leye_Up: 257   # 0.47 cm
  Leye_Down: 329   # 0.71 cm
  Leye_Inside: 343   # 0.54 cm
  Leye_Outside: 346   # 0.30 cm
  Reye_Up: 27   # 0.14 cm
  Reye_Down: 100   # 0.58 cm
  Reye_Inside: 188   # 0.45 cm
  Reye_Outside: 111   # 0.54 cm
  Lcheek_Up: 280   # 0.60 cm
  Lcheek_Down: 434   # 1.06 cm
  Lcheek_Outside: 376   # 1.35 cm
  Rcheek_up: 50   # 0.59 cm
  Rcheek_Down: 192   # 0.88 cm
  Rcheek_Outside: 137   # 1.32 cm
  Mouth_Up: 164   # 0.62 cm
  Mouth_Down: 17   # 0.47 cm
  Mouth_UpL1: 391   # 0.81 cm
  Mouth_Lend: 410   # 0.66 cm
  Mouth_UpR1: 165   # 0.77 cm
  Mouth_Rend: 186   # 0.70 cm
  Mouth_DownL: 405   # 0.32 cm
  Mouth_DownR: 181   # 0.67 cm
  Chin: 199   # 0.52 cm
  Chin_R1: 170   # 0.57 cm
  Chin_R2: 138   # 1.15 cm
  Chin_L1: 395   # 0.81 cm
  Chin_L2: 364   # 1.31 cm
