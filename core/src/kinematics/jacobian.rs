//! Geometric Jacobian of the end-effector in the base frame.

use super::chain::ArmChain;
use super::fk::{joint_axis, ArmScratch};
use nalgebra::{Matrix6xX, Vector3};

/// Geometric Jacobian `[v; ω] = J q̇` of the E frame origin, in base coordinates, from a scratch
/// filled by [`super::fk_all`] at the same `q`. Writes into `jac` (6 × dof).
///
/// ```
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # use trocar::kinematics::{fk_all, jacobian, ArmScratch};
/// # let Ok(path) = resolve_robot("g1") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let arm = robot.arm(Side::Left);
/// let mut s = ArmScratch::new(arm);
/// let q = vec![0.1; arm.dof()];
/// fk_all(arm, &mut s, &q);
/// let mut j = nalgebra::Matrix6xX::zeros(arm.dof());
/// jacobian(arm, &s, &mut j);
/// // Angular part of the first column is the first joint's axis (unit).
/// assert!((j.fixed_view::<3, 1>(3, 0).norm() - 1.0).abs() < 1e-12);
/// ```
pub fn jacobian(arm: &ArmChain, scratch: &ArmScratch, jac: &mut Matrix6xX<f64>) {
    let pe = scratch.base_from_ee.p;
    for i in 0..arm.dof() {
        let (p, z) = joint_axis(arm, scratch, i);
        let (v, w) = if arm.segs[i].prismatic {
            (z, Vector3::zeros())
        } else {
            (z.cross(&(pe - p)), z)
        };
        jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        jac.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
    }
}
