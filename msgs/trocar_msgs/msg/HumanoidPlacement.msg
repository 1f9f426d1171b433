# One humanoid's placement in the operating room, as planned. Every frame named here is on /tf_static
# (world -> <name>/pelvis -> <name>/<side>_ee -> <name>/<side>_tool_base), so composing
# base * left_ee * left_mount gives world_from_tool_base of the left arm. For RViz the placement node
# also latches <name>/robot_description (the robot's URDF, links and joints prefixed <name>/) and
# <name>/joint_states (left_joints, right_joints and the locked joints, by prefixed joint name).

string name                                   # instance name of this humanoid in the plan: <robot>_<index>
string robot                                  # robot model name, as in robots/<name>/robot.yaml
geometry_msgs/PoseStamped base                # world_from_base: base (pelvis) pose; header.frame_id = "world"; also latched on <name>/base_pose
geometry_msgs/TransformStamped left_ee        # base_from_ee of the left arm at left_joints; header.frame_id = <name>/pelvis, child_frame_id = <name>/left_ee
geometry_msgs/TransformStamped right_ee       # base_from_ee of the right arm at right_joints; header.frame_id = <name>/pelvis, child_frame_id = <name>/right_ee
geometry_msgs/TransformStamped left_mount     # ee_from_tool_base of the left arm's tool mount; header.frame_id = <name>/left_ee, child_frame_id = <name>/left_tool_base
geometry_msgs/TransformStamped right_mount    # ee_from_tool_base of the right arm's tool mount; header.frame_id = <name>/right_ee, child_frame_id = <name>/right_tool_base
float64[] left_joints                         # left arm configuration [rad] (the arm's joint order in robot.yaml): an IK solution for one
                                              # target of its port (see PortReach.ik_solution), else the arm's nominal configuration
float64[] right_joints                        # right arm configuration [rad], likewise
float64 table_height                          # operating table height used for the plan [m]
PortReach[] ports                             # per port held by this humanoid (the planner's assignment), by port id
