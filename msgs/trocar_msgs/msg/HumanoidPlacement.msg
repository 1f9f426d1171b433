# One humanoid's placement in the operating room, as planned.

string name                                   # instance name of this humanoid in the plan
string robot                                  # robot model name, as in robots/<name>/robot.yaml
geometry_msgs/PoseStamped base                # world_from_base: base (pelvis) pose; header.frame_id = "world"
geometry_msgs/TransformStamped left_mount     # ee_from_tool_base of the left arm's tool mount; header.frame_id = left EE frame, child_frame_id = its tool base
geometry_msgs/TransformStamped right_mount    # ee_from_tool_base of the right arm's tool mount; header.frame_id = right EE frame, child_frame_id = its tool base
float64 table_height                          # operating table height used for the plan [m]
PortReach[] ports                             # per port served by this humanoid: its reach
