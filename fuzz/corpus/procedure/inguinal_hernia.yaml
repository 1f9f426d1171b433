# Robotic inguinal hernia repair (right groin, TAPP): camera near the umbilicus, 2 tool ports 7 cm to either side (reference Sec. IV-A)
# Layout choices and sources: config/procedures/README.md. Frame T: x to the head, y to the patient's right, z up.
name: inguinal_hernia
description: "Robotic inguinal hernia repair (right groin, TAPP): camera near the umbilicus, 2 tool ports 7 cm to either side (reference Sec. IV-A)"
table:
  top: { length: 2.0, width: 0.55, thickness: 0.08 }   # m; frame T at the centre of the top surface
  height_range: [0.60, 1.00]   # m, top surface centre above the floor; placement searches this range
  default_height: 0.80
  tilt_deg: 20              # > 0 Trendelenburg (head down), < 0 reverse Trendelenburg (head up)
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
# Cones aim at the right posterior inguinal ROI centre (0.06, 0.07, 0.13): ~10 x 10 cm plus 4-5 cm cranially.
ports:
  - id: 1   # left-hand instrument, 7 cm left of the camera; cone volume 865.2 cm3 (Table II: 865)
    role: tool
    tool: wristed
    rcm: [0.18, -0.07, 0.258]   # 4 cm outward from the torso skin
    cone: { aim: [0.06, 0.07, 0.13], span_deg: 30, r_min: 0.187, r_max: 0.2623 }   # aim 22.4 cm away
    humanoid: 0
    arm: right
  - id: 2   # camera at the umbilicus; cone volume 865.1 cm3 (Table II: 865)
    role: camera
    tool: endoscope
    rcm: [0.18, 0.0, 0.27]   # 4 cm outward from the torso skin
    cone: { aim: [0.06, 0.07, 0.13], span_deg: 30, r_min: 0.149, r_max: 0.2456 }   # aim 19.7 cm away
    humanoid: 0
    arm: left
  - id: 3   # right-hand instrument, 7 cm right of the camera; humanoid 1 holds only this port; cone volume 873.6 cm3 (Table II: 874)
    role: tool
    tool: wristed
    rcm: [0.18, 0.07, 0.258]   # 4 cm outward from the torso skin
    cone: { aim: [0.06, 0.07, 0.13], span_deg: 32, r_min: 0.122, r_max: 0.2287 }   # aim 17.5 cm away
    humanoid: 1
    arm: right
