//! `sensor_msgs`: [`JointState`] (a robot's posture, for robot_state_publisher) and
//! [`CompressedImage`], which `visualization_msgs/Marker` embeds.

use crate::std_msgs::Header;

ros_message! {
    "sensor_msgs/msg/CompressedImage";
    /// A compressed image (e.g. a marker texture).
    pub struct CompressedImage {
        pub header: Header,
        /// `"jpeg"`, `"png"`, … (see the ROS definition for the full convention).
        pub format: String,
        pub data: Vec<u8>,
    }
}

ros_message! {
    "sensor_msgs/msg/JointState";
    /// The state of named joints; the arrays are parallel to `name` or empty.
    pub struct JointState {
        pub header: Header,
        pub name: Vec<String>,
        /// rad (revolute) or m (prismatic).
        pub position: Vec<f64>,
        pub velocity: Vec<f64>,
        pub effort: Vec<f64>,
    }
}
