# Robotic cholecystectomy: camera at the umbilicus, 2 tool ports and 1 retraction port on an arc centred on the gallbladder (reference Sec. IV-A)
# Layout choices and sources: config/procedures/README.md. Frame T: x to the head, y to the patient's right, z up.
name: cholecystectomy
description: "Robotic cholecystectomy: camera at the umbilicus, 2 tool ports and 1 retraction port on an arc centred on the gallbladder (reference Sec. IV-A)"
table:
  top: { length: 2.0, width: 0.55, thickness: 0.08 }   # m; frame T at the centre of the top surface
  height_range: [0.60, 1.00]   # m, top surface centre above the floor; placement searches this range
  default_height: 0.80
  tilt_deg: -20              # > 0 Trendelenburg (head down), < 0 reverse Trendelenburg (head up)
# Patient (supine, head towards +x, 1.80 m adult; umbilicus at x = 0.18): simple solids in T for clearance.
patient:
  - { name: torso, capsule: { a: [-0.02, 0.0, 0.06], b: [0.56, 0.0, 0.06], radius: 0.17 } }   # skin model
  - { name: head, sphere: { centre: [0.79, 0.0, 0.11], radius: 0.11 } }
  - { name: left_leg, capsule: { a: [-0.06, -0.09, 0.07], b: [-0.88, -0.09, 0.07], radius: 0.07 } }
  - { name: right_leg, capsule: { a: [-0.06, 0.09, 0.07], b: [-0.88, 0.09, 0.07], radius: 0.07 } }
  - { name: left_arm, capsule: { a: [0.52, -0.215, 0.05], b: [-0.04, -0.215, 0.05], radius: 0.05 } }   # tucked
  - { name: right_arm, capsule: { a: [0.52, 0.215, 0.05], b: [-0.04, 0.215, 0.05], radius: 0.05 } }
room:
  x: [-3.0, 3.0]        # m, world floor bounds for robot bases
  y: [-2.5, 2.5]
  table_clearance: 0.05 # m, footprint to table/patient outline
  robot_spacing: 0.10   # m, footprint to footprint
# Cones aim at the gallbladder centre (0.36, 0.08, 0.14); span and depth cover it plus ~2 cm.
ports:
  - id: 1   # left-hand instrument, patient's left of the umbilicus; cone volume 531.8 cm3 (Table II: 532)
    role: tool
    tool: wristed
    rcm: [0.217, -0.0555, 0.2625]   # 4 cm outward from the torso skin
    cone: { aim: [0.36, 0.08, 0.14], span_deg: 24, r_min: 0.197, r_max: 0.2663 }   # aim 23.2 cm away
    humanoid: 0
    arm: right
  - id: 2   # camera at the umbilicus; cone volume 532.4 cm3 (Table II: 532)
    role: camera
    tool: endoscope
    rcm: [0.18, 0.0, 0.27]   # 4 cm outward from the torso skin
    cone: { aim: [0.36, 0.08, 0.14], span_deg: 24, r_min: 0.203, r_max: 0.2697 }   # aim 23.6 cm away
    humanoid: 0
    arm: left
  - id: 3   # right-hand instrument; cone volume 391.9 cm3 (Table II: 392)
    role: tool
    tool: wristed
    rcm: [0.1636, 0.0647, 0.2598]   # 4 cm outward from the torso skin
    cone: { aim: [0.36, 0.08, 0.14], span_deg: 20, r_min: 0.193, r_max: 0.2679 }   # aim 23.1 cm away
    humanoid: 1
    arm: right
  - id: 4   # fundus retraction, right flank; cone volume 531.6 cm3 (Table II: 532)
    role: retraction
    tool: wristed
    rcm: [0.1698, 0.1311, 0.224]   # 4 cm outward from the torso skin
    cone: { aim: [0.36, 0.08, 0.14], span_deg: 24, r_min: 0.174, r_max: 0.2546 }   # aim 21.4 cm away
    humanoid: 1
    arm: left
