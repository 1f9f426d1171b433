# One port of a procedure, as given to the placement planner.

uint32 id                             # port id
string tool                           # tool name, as in config/tools
geometry_msgs/Point rcm               # remote centre of motion in the world frame [m]
string humanoid                       # humanoid instance assigned to the port; empty: let the planner choose
string arm                            # arm assigned to the port; empty: let the planner choose
geometry_msgs/PoseArray tip_targets   # tool-tip targets; empty: the planner samples n_targets itself
