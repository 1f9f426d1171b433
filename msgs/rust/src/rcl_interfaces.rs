//! `rcl_interfaces/msg/Log`: not redefined. ros2-client's `Node` already publishes it on `/rosout`
//! (`NodeOptions::enable_rosout`, on by default; log with `ros2_client::rosout!`), using its own
//! [`Log`] type. `tests/definitions.rs` checks that type's wire layout against the ROS definition.

pub use ros2_client::Log;

/// Full ROS type name of [`Log`].
pub const LOG_TYPE_NAME: &str = "rcl_interfaces/msg/Log";
