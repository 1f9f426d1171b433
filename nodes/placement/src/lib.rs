//! The placement node's goal checks and outputs, as a library: `main.rs` and `worker.rs` are the ROS
//! side, and the fuzz targets (`fuzz/`) call [`goal::check`] directly with arbitrary goals.

pub mod config;
pub mod description;
pub mod goal;
pub mod outputs;
pub mod scene;
pub mod stop;
