//! `sensor_msgs`: only [`CompressedImage`], which `visualization_msgs/Marker` embeds.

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
