//! Arm kinematics: chains, forward kinematics, Jacobians, inverse kinematics, self-collision.
//!
//! Model/scratch split: [`ArmChain`] is immutable and shared; [`ArmScratch`] is per thread.

mod chain;
pub(crate) mod collision;
mod fk;
pub mod ik;
mod jacobian;
pub mod trig;

pub use chain::{ArmChain, Frame};
pub use collision::{CollisionScratch, SelfCollision};
pub(crate) use fk::fk_finish;
pub use fk::{fk, fk_all, fk_ee, fk_joint, fk_sincos, ArmScratch};
pub use ik::{ik, IkOptions, IkOutcome, IkSolution, IkTarget};
pub use jacobian::jacobian;
pub use trig::sin_cos;
