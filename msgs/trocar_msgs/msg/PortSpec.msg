# One port of a procedure, as given to the placement planner: refines the procedure's port `id`.

uint32 id                             # port id; must be a port of the goal's procedure, listed once
string tool                           # tool name, as in config/tools; empty: the procedure's; else it must equal the procedure's
geometry_msgs/Point rcm               # remote centre of motion in the world frame at the procedure's default table height [m];
                                      # used with tip_targets (must lie outside the table), ignored when tip_targets is empty; always finite
string humanoid                       # humanoid holding the port: "<robot>_<i>" for robots[i] of the goal;
                                      # empty: the planner chooses (method every-port only; other methods refuse the goal)
string arm                            # "left" or "right": the arm holding the port (at most one port per arm);
                                      # empty: the planner chooses (method every-port only; other methods refuse the goal)
geometry_msgs/PoseArray tip_targets   # tool-tip targets in "world" (frame_id empty or "world") at the default table height;
                                      # empty: the planner samples n_targets from the port's cone
