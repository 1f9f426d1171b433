# Tool-tip targets for one trocar port: the tip poses a tool inserted through the port's remote
# centre of motion (RCM) must reach. header.frame_id is the frame of rcm and tip_targets (usually "world").

std_msgs/Header header
uint32 port                         # port id, as in the procedure file
string tool                         # tool name, as in config/tools
geometry_msgs/Point rcm             # remote centre of motion (the incision point) [m]
geometry_msgs/PoseArray tip_targets # tool-tip target poses (tip frame: x along the viewing/working axis)
