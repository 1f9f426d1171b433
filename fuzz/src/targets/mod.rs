//! The fuzz targets: each a function of arbitrary bytes that gives a value (`Ok`) or a clear error
//! (`Err` with a message). See [`all`] for the list and `fuzz/README.md` for the input formats.

pub mod capmap;
pub mod fixtures;
pub mod requests;
pub mod robot;
pub mod ros;
pub mod task;

pub use crate::engine::Outcome;
use crate::engine::Target;

const YAML: &[&str] = &[
    ": ",
    "- ",
    "\n  ",
    "[",
    "]",
    "{",
    "}",
    "~",
    "null",
    "true",
    "&a ",
    "*a",
    "<<: *a",
    "!!str ",
    "!!binary ",
    "'",
    "\"",
    "|\n",
    ">\n",
    "---\n",
    "...\n",
    "? ",
    "#",
    ".nan",
    ".inf",
    "-.inf",
    "1e309",
    "/dev/zero",
    "/proc/self/mem",
    "../",
];

const ROBOT: &[&str] = &[
    "urdf: ",
    "base_frame: ",
    "standing_base_height: ",
    "crouch_range: ",
    "footprint: ",
    "locked_joints: ",
    "arms:",
    "left:",
    "right:",
    "tip_link: ",
    "joints: ",
    "ee_frame: ",
    "nominal: ",
    "ee_offset: ",
    "xyz: ",
    "rpy: ",
    "tool_mount: ",
    "translation: ",
    "allowed_collisions: ",
    "/dev/zero",
    "pelvis",
    "left_hand",
    "left_pitch",
];

const URDF: &[&str] = &[
    "<robot name=\"r\">",
    "</robot>",
    "<link name=\"a\"/>",
    "<link name=\"b\">",
    "</link>",
    "<joint name=\"j\" type=\"revolute\">",
    "type=\"prismatic\"",
    "type=\"continuous\"",
    "type=\"floating\"",
    "type=\"planar\"",
    "type=\"fixed\"",
    "</joint>",
    "<parent link=\"a\"/>",
    "<child link=\"b\"/>",
    "<origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>",
    "<axis xyz=\"0 0 0\"/>",
    "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>",
    "<collision>",
    "</collision>",
    "<geometry>",
    "</geometry>",
    "<box size=\"1 1 1\"/>",
    "<cylinder radius=\"0.1\" length=\"-1\"/>",
    "<sphere radius=\"0\"/>",
    "<capsule radius=\"1\" length=\"1\"/>",
    "<mesh filename=\"package://x.stl\" scale=\"0 0 0\"/>",
    "<material>",
    "<!--",
    "-->",
    "<![CDATA[",
    "]]>",
    "&amp;",
    "&#0;",
    "<?xml version=\"1.0\"?>",
    "<!DOCTYPE r [<!ENTITY e \"x\">]>",
    "&e;",
    "NaN",
    "inf",
    "1e300",
];

const PROCEDURE: &[&str] = &[
    "name: ",
    "table:",
    "patient:",
    "room:",
    "ports:",
    "id: ",
    "tool: ",
    "rcm: ",
    "cone:",
    "humanoid: ",
    "arm: ",
    "any",
    "height_range: ",
    "default_height: ",
    "tilt: ",
    "endoscope",
    "wristed",
    "../tools/endoscope.yaml",
    "/dev/zero",
    "/proc/kcore",
    "/etc/passwd",
];

const TOOL: &[&str] = &[
    "name: ",
    "kind: ",
    "endoscope",
    "wristed",
    "insertion_range: ",
    "eps_rcm: ",
    "shaft_length: ",
    "wrist:",
    "pitch_to_yaw: ",
    "yaw_to_tip: ",
    "limits: ",
    "view_angle: ",
];

const ARGS: &[&str] = &[
    "--ros-args\n",
    "-p\n",
    "--param\n",
    "--params-file\n",
    "-r\n",
    "--remap\n",
    "--log-level\n",
    "--\n",
    "-e\n",
    "--enclave\n",
    "__ns:=/x\n",
    "__node:=n\n",
    "__name:=n\n",
    "robots:=[g1]\n",
    "grid.voxel:=0.05\n",
    "grid.directions:=0\n",
    "markers.max_points:=0\n",
    "query.max_poses:=-1\n",
    "roll_samples:=361\n",
    "max_targets:=99999999999\n",
    "plan.options_file:=/dev/zero\n",
    "cache_dir:=/dev/null\n",
    "/dev/zero\n",
    "~/x:=y\n",
    "capmap_server:\n  ros__parameters:\n",
    "/**:\n  ros__parameters:\n",
    "result_timeout_s:=nan\n",
    "eval.samples:=0\n",
    "method:=heuristic\n",
    "debug\n",
    "fatal\n",
];

const NONE: &[&str] = &[];

const fn text(
    name: &'static str,
    about: &'static str,
    run: fn(&[u8]) -> Outcome,
    dict: &'static [&'static str],
) -> Target {
    Target {
        name,
        about,
        run,
        dict,
        text: true,
        max_len: 1 << 16,
    }
}

const fn binary(name: &'static str, about: &'static str, run: fn(&[u8]) -> Outcome) -> Target {
    Target {
        name,
        about,
        run,
        dict: NONE,
        text: false,
        max_len: 1 << 17,
    }
}

/// Every target.
pub fn all() -> Vec<Target> {
    vec![
        binary("capmap_file", "a capability-map file as on disk; loaded maps are queried", capmap::file),
        text("capmap_header", "a map's JSON header, NUL, its payload: behind a valid prefix and checksum", capmap::header, YAML),
        text("urdf", "URDF text: parsed, checked as a tree, posed", robot::urdf, URDF),
        text("robot_yaml", "robot.yaml text", robot::robot_yaml, ROBOT),
        text("robot", "robot.yaml, '#--- urdf ---', URDF: loaded, then FK, IK, collision, reach, map box", robot::robot, ROBOT),
        text("procedure", "procedure YAML: loaded with its tools, placed, S_B gridded, targets sampled", task::procedure, PROCEDURE),
        text("tool", "tool YAML: kinematics and RCM inversion", task::tool, TOOL),
        text("plan_options", "placement options YAML (plan.options_file)", task::plan_options, YAML),
        text("ros_args", "ROS arguments (one a line), '#--- params file ---', a params file: every node's start-up", ros::ros_args, ARGS),
        binary("query_reachability", "an arbitrary QueryReachability request to capmap_server", requests::query_reachability),
        binary("plan_tool_base", "an arbitrary PlanToolBase request to port_planner", requests::plan_tool_base),
        binary("port_targets", "an arbitrary PortTargets message to port_planner", requests::port_targets),
        binary("plan_placement", "an arbitrary PlanPlacement goal to placement: checked, targets sampled", requests::plan_placement),
        binary("ros_wire", "a type byte and a request or goal in CDR, as off the wire", requests::wire),
    ]
}

/// The target named `name`.
pub fn find(name: &str) -> Option<Target> {
    all().into_iter().find(|t| t.name == name)
}
