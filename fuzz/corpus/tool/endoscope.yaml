# Passive endoscope (laparoscope): a rigid shaft along +x of the tool base t0, the tip (camera) at its end.
# t0_from_tip = Trans(shaft_length, 0, 0) * Ry(view_angle_deg). 0 deg: forward-viewing (tip x = shaft axis).
# Values are illustrative for a 10 mm, 0 deg laparoscope held at its proximal end (see config/procedures/README.md).
name: endoscope
kind: endoscope
shaft_length: 0.45            # m, t0 -> tip
view_angle_deg: 0.0
# Rolling a 0 deg scope about its shaft only rotates the image, which the video processor rotates back (the
# horizon is kept by software): the tool-base roll about the shaft is free, like the wristed tool's.
# Set false to hold the sampled roll (or for an angled scope, where rolling changes the view: refused).
roll_free: true
# s = distance from t0 to the RCM along the shaft (reference eq. rcm_insertion). Tip depth below the RCM is
# shaft_length - s, so the tip may be 0.05 .. 0.37 m inside the port.
insertion_range: [0.08, 0.40] # m
eps_rcm: 1.0e-4               # m, tolerance on |g_rcm|
