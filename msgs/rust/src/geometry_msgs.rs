//! `geometry_msgs`: points, poses and transforms. Quaternions are `x, y, z, w`.

use crate::std_msgs::Header;

ros_message! {
    "geometry_msgs/msg/Point";
    /// A position in free space [m].
    #[derive(Copy)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
}

ros_message! {
    "geometry_msgs/msg/Vector3";
    /// A vector in free space (a direction, translation or scale).
    #[derive(Copy)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
}

ros_message! {
    "geometry_msgs/msg/Quaternion", manual_default;
    /// An orientation as a quaternion `x, y, z, w`. The default is the identity (`w = 1`), as in
    /// the ROS definition.
    #[derive(Copy)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

impl Point {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Point { x, y, z }
    }
}

impl Vector3 {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Vector3 { x, y, z }
    }
}

impl Quaternion {
    pub const fn new(x: f64, y: f64, z: f64, w: f64) -> Self {
        Quaternion { x, y, z, w }
    }
}

ros_message! {
    "geometry_msgs/msg/Pose";
    /// A position and an orientation.
    #[derive(Copy)]
    pub struct Pose {
        pub position: Point,
        pub orientation: Quaternion,
    }
}

ros_message! {
    "geometry_msgs/msg/PoseArray";
    /// Poses in one frame (`header.frame_id`).
    pub struct PoseArray {
        pub header: Header,
        pub poses: Vec<Pose>,
    }
}

ros_message! {
    "geometry_msgs/msg/PoseStamped";
    /// A pose in a frame, with a timestamp.
    pub struct PoseStamped {
        pub header: Header,
        pub pose: Pose,
    }
}

ros_message! {
    "geometry_msgs/msg/Transform";
    /// A rigid transform: translation, then rotation.
    #[derive(Copy)]
    pub struct Transform {
        pub translation: Vector3,
        pub rotation: Quaternion,
    }
}

ros_message! {
    "geometry_msgs/msg/TransformStamped";
    /// The transform `header.frame_id` ← `child_frame_id`, i.e. `parent_from_child`: it maps
    /// coordinates in the child frame to coordinates in the parent frame.
    pub struct TransformStamped {
        pub header: Header,
        pub child_frame_id: String,
        pub transform: Transform,
    }
}
