# Reach of one arm at one port for a placement.

uint32 port               # port id
string arm                # arm that holds the port ("left" or "right"); chosen by the planner when the goal left it open
geometry_msgs/Point rcm   # the port's remote centre of motion in "world" at the planned table height [m]; frame port_<id> on /tf_static
uint32 n_targets          # number of tip targets evaluated (0: not verified, e.g. canceled before this port)
float64 predicted_reach   # fraction of targets reachable according to the capability map, in [0, 1]
float64 verified_reach    # fraction of targets reached by inverse kinematics, in [0, 1]
bool ik_solution          # the arm's joints in HumanoidPlacement are an IK solution for a target of this port (false: nominal)
