# Tool-base poses t0 derived from a PortTargets message: for every tip target, the tool-base poses
# (sampled over the roll about the shaft) that put the tool tip on the target with the shaft through
# the RCM. header.frame_id is the frame of tool_base_poses (the frame of the PortTargets).

std_msgs/Header header
uint32 port                             # port id, copied from the PortTargets
geometry_msgs/PoseArray tool_base_poses # all tool-base poses, grouped by tip target
uint32[] target_index                   # per tool-base pose: index into PortTargets.tip_targets it came from
bool[] target_valid                     # per tip target: a tool-base pose exists (tool kinematics solved)
string[] target_reason                  # per tip target: why it is invalid; empty when valid
