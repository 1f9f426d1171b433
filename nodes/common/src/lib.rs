//! Shared plumbing of trocar's ROS 2 nodes (`nodes/*`), so each node's `main.rs` is only its own logic:
//!
//! | module | what |
//! |---|---|
//! | [`args`] | the ROS 2 command line (`--ros-args -p/-r/--params-file/--log-level ... --`) as rcl parses it |
//! | [`params`] | typed parameters: declared defaults < params YAML files (`node: ros__parameters:`) < `-p` |
//! | [`names`] | name expansion (`~/x`, relative, absolute), namespaces and remapping (`-r from:=to`, `__ns`, `__node`) |
//! | [`runtime`] | [`runtime::RosNode`]: domain id from `ROS_DOMAIN_ID`, context, node, spinner, `/rosout` logger, Ctrl-C/SIGTERM |
//! | [`convert`] | checked conversions between geometry messages and nalgebra |
//! | [`map_params`] | the capability-map parameters (grid, build, cache) of the nodes that use maps |
//! | [`action`] | a non-blocking action server host (goals, cancel, results kept for late or lost clients) |
//! | [`definitions`] | full concatenated `.msg` definitions (for rosbag2 schemas) |
//! | [`bag`] | a rosbag2 writer: MCAP storage, `ros2msg` schemas, CDR messages, `metadata.yaml` |

pub mod action;
pub mod args;
pub mod bag;
pub mod convert;
pub mod definitions;
pub mod map_params;
pub mod names;
pub mod params;
pub mod runtime;

pub use runtime::{join_within, Logger, RosNode, Shutdown};
