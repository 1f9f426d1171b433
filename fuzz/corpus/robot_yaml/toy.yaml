name: toy
urdf: toy.urdf
base_frame: pelvis
standing_base_height: 1.0
footprint: { length: 0.3, width: 0.5 }
arms:
  left:
    tip_link: left_hand
    joints: [left_pitch, left_roll_j, left_elbow, left_wrist]
    ee_frame: left_ee
    nominal: [0.0, 0.3, -0.5, 0.0]
  right:
    tip_link: right_hand
    joints: [right_pitch, right_roll_j, right_elbow, right_wrist]
    ee_frame: right_ee
    nominal: [0.0, -0.3, -0.5, 0.0]
allowed_collisions:
  - [pelvis, left_upper]
  - [pelvis, right_upper]
