//! The `trocar_msgs` package (definitions in `msgs/trocar_msgs/`; see the comments there for units
//! and frames).

/// `trocar_msgs/msg/*`.
pub mod msg {
    use crate::geometry_msgs::{Point, PoseArray, PoseStamped, TransformStamped};
    use crate::std_msgs::Header;

    ros_message! {
        "trocar_msgs/msg/CapabilityMapMetadata";
        /// Metadata of one capability map (a voxel grid over an arm's workspace, in the base frame
        /// `header.frame_id`).
        pub struct CapabilityMapMetadata {
            pub header: Header,
            pub robot: String,
            pub arm: String,
            pub model_hash: String,
            pub file_hash: String,
            /// Voxel edge length [m].
            pub voxel_size: f64,
            pub n_directions: u32,
            pub n_rolls: u32,
            /// Minimum corner of the grid in the base frame [m].
            pub origin: Point,
            /// Voxel counts along x, y, z.
            pub dims: [u32; 3],
            pub reachable_bins: u64,
            pub reachable_voxels: u64,
            pub samples: u64,
            /// Convergence curve: sample counts ...
            pub convergence_samples: Vec<u64>,
            /// ... and the reachable bins after that many samples (same length).
            pub convergence_reachable_bins: Vec<u64>,
            /// Derived from the other arm's map by the mirror `S = diag(1, -1, 1)`.
            pub mirrored: bool,
        }
    }

    ros_message! {
        "trocar_msgs/msg/CapabilityMapList";
        /// All loaded capability maps.
        pub struct CapabilityMapList {
            pub maps: Vec<CapabilityMapMetadata>,
        }
    }

    ros_message! {
        "trocar_msgs/msg/PortTargets";
        /// Tool-tip targets of one port (`header.frame_id`: frame of `rcm` and `tip_targets`).
        pub struct PortTargets {
            pub header: Header,
            pub port: u32,
            pub tool: String,
            /// Remote centre of motion [m].
            pub rcm: Point,
            pub tip_targets: PoseArray,
        }
    }

    ros_message! {
        "trocar_msgs/msg/ToolBaseTargets";
        /// Tool-base poses derived from a [`PortTargets`].
        pub struct ToolBaseTargets {
            pub header: Header,
            pub port: u32,
            pub tool_base_poses: PoseArray,
            /// Per tool-base pose: index of the tip target it came from.
            pub target_index: Vec<u32>,
            /// Per tip target: a tool-base pose exists.
            pub target_valid: Vec<bool>,
            /// Per tip target: why it is invalid (empty when valid).
            pub target_reason: Vec<String>,
        }
    }

    ros_message! {
        "trocar_msgs/msg/PortReach";
        /// Reach of one arm at one port.
        pub struct PortReach {
            pub port: u32,
            pub arm: String,
            /// The port's RCM in `world` at the planned table height [m] (frame `port_<id>`).
            pub rcm: Point,
            /// Targets evaluated (0: not verified).
            pub n_targets: u32,
            /// Fraction reachable per the capability map, in `[0, 1]`.
            pub predicted_reach: f64,
            /// Fraction reached by inverse kinematics, in `[0, 1]`.
            pub verified_reach: f64,
            /// The arm's joints in the placement are an IK solution for a target of this port.
            pub ik_solution: bool,
        }
    }

    ros_message! {
        "trocar_msgs/msg/HumanoidPlacement";
        /// One humanoid's planned placement.
        pub struct HumanoidPlacement {
            pub name: String,
            pub robot: String,
            /// `world_from_base` (header.frame_id = "world").
            pub base: PoseStamped,
            /// Left arm's `base_from_ee` at `left_joints`.
            pub left_ee: TransformStamped,
            /// Right arm's `base_from_ee` at `right_joints`.
            pub right_ee: TransformStamped,
            /// Left arm's `ee_from_tool_base`.
            pub left_mount: TransformStamped,
            /// Right arm's `ee_from_tool_base`.
            pub right_mount: TransformStamped,
            /// Left arm configuration [rad].
            pub left_joints: Vec<f64>,
            /// Right arm configuration [rad].
            pub right_joints: Vec<f64>,
            /// [m]
            pub table_height: f64,
            pub ports: Vec<PortReach>,
        }
    }

    ros_message! {
        "trocar_msgs/msg/PortSpec";
        /// One port of a procedure, as given to the placement planner.
        pub struct PortSpec {
            pub id: u32,
            pub tool: String,
            /// Remote centre of motion in the world frame at the default table height [m]
            /// (used with `tip_targets`).
            pub rcm: Point,
            /// Humanoid `<robot>_<i>` holding the port; empty: the planner chooses (every-port).
            pub humanoid: String,
            /// Arm holding the port; empty: the planner chooses (every-port).
            pub arm: String,
            /// Tip targets; empty: the planner samples `n_targets`.
            pub tip_targets: PoseArray,
        }
    }
}

/// `trocar_msgs/srv/*`: a marker type per service (implementing [`RosService`](crate::RosService))
/// and its `*Request` / `*Response` messages.
pub mod srv {
    use super::msg::{PortTargets, ToolBaseTargets};
    use crate::geometry_msgs::PoseArray;

    ros_message! {
        "trocar_msgs/srv/QueryReachability_Request";
        /// Poses (in `poses.header.frame_id`, the robot's base frame) to look up.
        pub struct QueryReachabilityRequest {
            pub robot: String,
            pub arm: String,
            pub poses: PoseArray,
        }
    }

    ros_message! {
        "trocar_msgs/srv/QueryReachability_Response";
        /// Per-pose reachability; arrays empty when `success` is false.
        pub struct QueryReachabilityResponse {
            pub success: bool,
            pub message: String,
            pub reachable: Vec<bool>,
            pub score: Vec<f32>,
            pub count: Vec<u32>,
        }
    }

    ros_service! {
        /// Capability-map lookup of tool poses.
        "trocar_msgs/srv/QueryReachability";
        pub struct QueryReachability { QueryReachabilityRequest, QueryReachabilityResponse }
    }

    ros_message! {
        "trocar_msgs/srv/PlanToolBase_Request";
        /// Tip targets to turn into tool-base poses.
        pub struct PlanToolBaseRequest {
            pub targets: PortTargets,
            /// Roll samples about the shaft per target (0: server default).
            pub roll_samples: u32,
        }
    }

    ros_message! {
        "trocar_msgs/srv/PlanToolBase_Response";
        /// The tool-base poses (meaningful when `success`).
        pub struct PlanToolBaseResponse {
            pub success: bool,
            pub message: String,
            pub result: ToolBaseTargets,
        }
    }

    ros_service! {
        /// Tool inverse kinematics through the RCM for one port.
        "trocar_msgs/srv/PlanToolBase";
        pub struct PlanToolBase { PlanToolBaseRequest, PlanToolBaseResponse }
    }
}

/// `trocar_msgs/action/*`: a marker type per action (implementing [`RosAction`](crate::RosAction))
/// and its `*Goal` / `*Result` / `*Feedback` messages.
pub mod action {
    use super::msg::{HumanoidPlacement, PortSpec};
    use crate::geometry_msgs::PoseStamped;

    ros_message! {
        "trocar_msgs/action/PlanPlacement_Goal";
        /// What to plan.
        pub struct PlanPlacementGoal {
            pub procedure: String,
            pub ports: Vec<PortSpec>,
            pub robots: Vec<String>,
            pub method: String,
            pub n_targets: u32,
            pub seed: u64,
        }
    }

    ros_message! {
        "trocar_msgs/action/PlanPlacement_Result";
        /// The plan.
        pub struct PlanPlacementResult {
            /// One of the constants (`SUCCESS`, ...), on every result.
            pub code: u8,
            /// `code == SUCCESS`.
            pub success: bool,
            /// For people; clients read `code`.
            pub message: String,
            /// One per humanoid, in humanoid order (on `CANCELED`: the partial best).
            pub placements: Vec<HumanoidPlacement>,
            /// `world_from_table` at the planned height and tilt.
            pub table: PoseStamped,
            pub elapsed_s: f64,
            /// Planned from the node's previous plan of the same procedure and robots.
            pub warm_start: bool,
        }
        consts {
            /// Planned.
            SUCCESS: u8 = 0,
            /// Another goal is running.
            BUSY: u8 = 1,
            /// Malformed goal; the message names the field.
            BAD_GOAL: u8 = 2,
            /// Valid goal, no placement.
            INFEASIBLE: u8 = 3,
            /// Canceled by the client.
            CANCELED: u8 = 4,
            /// The node failed.
            INTERNAL_ERROR: u8 = 5,
        }
    }

    ros_message! {
        "trocar_msgs/action/PlanPlacement_Feedback";
        /// Progress while planning.
        pub struct PlanPlacementFeedback {
            pub phase: String,
            /// In `[0, 1]`.
            pub progress: f32,
            pub best_score: f64,
        }
    }

    ros_action! {
        /// Placement planning for a procedure.
        "trocar_msgs/action/PlanPlacement";
        pub struct PlanPlacement { PlanPlacementGoal, PlanPlacementResult, PlanPlacementFeedback }
    }
}
