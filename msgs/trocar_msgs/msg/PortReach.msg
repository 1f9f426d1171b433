# Reach of one arm at one port for a placement.

uint32 port               # port id
string arm                # arm that serves the port
uint32 n_targets          # number of tip targets evaluated
float64 predicted_reach   # fraction of targets reachable according to the capability map, in [0, 1]
float64 verified_reach    # fraction of targets reached by inverse kinematics, in [0, 1]
