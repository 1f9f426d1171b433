//! `tf2_msgs`: [`TFMessage`], the type of `/tf` and `/tf_static`.

use crate::geometry_msgs::TransformStamped;

ros_message! {
    "tf2_msgs/msg/TFMessage";
    /// A batch of transforms (on `/tf_static`: published once, transient-local).
    pub struct TFMessage {
        pub transforms: Vec<TransformStamped>,
    }
}
