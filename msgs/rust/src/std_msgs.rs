//! `std_msgs`: [`Header`], [`ColorRGBA`] and [`StringMsg`] (`std_msgs/String`, the type of
//! `robot_description`).

use crate::builtin_interfaces::Time;

ros_message! {
    "std_msgs/msg/Header";
    /// Timestamp and coordinate frame of stamped data.
    pub struct Header {
        /// When the data was acquired / is valid.
        pub stamp: Time,
        /// The frame the data is expressed in.
        pub frame_id: String,
    }
}

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

ros_message! {
    "std_msgs/msg/ColorRGBA";
    /// A colour, each component in `[0, 1]`.
    pub struct ColorRGBA {
        pub r: f32,
        pub g: f32,
        pub b: f32,
        pub a: f32,
    }
}

impl ColorRGBA {
    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> Self {
        ColorRGBA { r, g, b, a }
    }
}

ros_message! {
    "std_msgs/msg/String";
    /// One string (named `StringMsg` here so that it does not shadow Rust's `String`).
    pub struct StringMsg {
        pub data: String,
    }
}
