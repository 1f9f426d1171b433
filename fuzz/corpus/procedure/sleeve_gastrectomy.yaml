# Robotic sleeve gastrectomy: camera near the umbilicus, 3 tool ports 7-8 cm apart, two in the left abdomen (reference Sec. IV-A)
# Layout choices and sources: config/procedures/README.md. Frame T: x to the head, y to the patient's right, z up.
name: sleeve_gastrectomy
description: "Robotic sleeve gastrectomy: camera near the umbilicus, 3 tool ports 7-8 cm apart, two in the left abdomen (reference Sec. IV-A)"
table:
  top: { length: 2.0, width: 0.55, thickness: 0.08 }   # m; frame T at the centre of the top surface
  height_range: [0.60, 1.00]   # m, top surface centre above the floor; placement searches this range
  default_height: 0.80
  tilt_deg: -25              # > 0 Trendelenburg (head down), < 0 reverse Trendelenburg (head up)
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
# Cones aim at the stomach/hiatus workspace centre (0.41, -0.045, 0.15): ~22 x 15 cm footprint plus the hiatus.
ports:
  - id: 1   # right-side instrument (liver edge / right hand); cone volume 2290.4 cm3 (Table II: 2290)
    role: tool
    tool: wristed
    rcm: [0.22, 0.05, 0.264]   # 4 cm outward from the torso skin
    cone: { aim: [0.41, -0.045, 0.15], span_deg: 44, r_min: 0.203, r_max: 0.2792 }   # aim 24.1 cm away
    humanoid: 0
    arm: right
  - id: 2   # camera 4 cm above and 2 cm left of the umbilicus; cone volume 3007.2 cm3 (Table II: 3009)
    role: camera
    tool: endoscope
    rcm: [0.22, -0.02, 0.269]   # 4 cm outward from the torso skin
    cone: { aim: [0.41, -0.045, 0.15], span_deg: 50, r_min: 0.183, r_max: 0.2684 }   # aim 22.6 cm away
    humanoid: 0
    arm: left
  - id: 3   # left abdominal instrument; cone volume 2288.9 cm3 (Table II: 2290)
    role: tool
    tool: wristed
    rcm: [0.22, -0.09, 0.2497]   # 4 cm outward from the torso skin
    cone: { aim: [0.41, -0.045, 0.15], span_deg: 44, r_min: 0.173, r_max: 0.2648 }   # aim 21.9 cm away
    humanoid: 1
    arm: right
  - id: 4   # left lateral instrument; cone volume 2496.4 cm3 (Table II: 2495)
    role: tool
    tool: wristed
    rcm: [0.25, -0.148, 0.209]   # 4 cm outward from the torso skin
    cone: { aim: [0.41, -0.045, 0.15], span_deg: 48, r_min: 0.150, r_max: 0.2488 }   # aim 19.9 cm away
    humanoid: 1
    arm: left
