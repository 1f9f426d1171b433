# Active wristed instrument with a distal 3-DoF pitch-yaw-roll wrist (gripper jaw opening ignored), after
# the 8 mm EndoWrist-style instruments of robotic laparoscopy. Shaft along +x of the tool base t0:
# t0_from_tip(q) = Trans(shaft_length,0,0) Ry(pitch) Trans(pitch_to_yaw,0,0) Rz(yaw) Trans(yaw_to_roll,0,0)
#                  Rx(roll) Trans(roll_to_tip,0,0)
name: wristed
kind: wristed
shaft_length: 0.45            # m, t0 -> wrist pitch axis
wrist:
  pitch_to_yaw: 0.009         # m, pitch axis -> yaw axis
  yaw_to_roll: 0.0            # m, yaw axis -> roll joint (the roll axis is the tip x axis)
  roll_to_tip: 0.012          # m, roll joint -> tip (jaw length)
  limits_deg:
    pitch: [-80.0, 80.0]
    yaw: [-80.0, 80.0]
    roll: [-180.0, 180.0]
# s = distance from t0 to the RCM along the shaft; the pitch axis is shaft_length - s = 0.05 .. 0.37 m
# beyond the RCM.
insertion_range: [0.08, 0.40] # m
eps_rcm: 1.0e-4               # m, tolerance on |g_rcm|
