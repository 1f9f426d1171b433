//! trocar core: kinematics, capability maps, surgical task model and placement for humanoids in
//! laparoscopic surgery. ROS-independent; see `ARCHITECTURE.md` for frames and conventions.

pub mod cancel;
pub mod capmap;
pub mod data_dir;
pub mod geometry;
pub mod kinematics;
mod linalg;
pub mod placement;
pub mod robot;
pub mod task;
pub mod yaml;
