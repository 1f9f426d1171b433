//! Levenberg–Marquardt over the arm joints and one free parameter φ of the target: E must reach
//! some member ᴮT_E(φ) of a one-parameter family of poses, φ kept inside an interval.
//!
//! The unknowns are (q, φ); the residual is that of [`super::ik`] against ᴮT_E(φ), and the Jacobian
//! gets one column more, −[v(φ); w·ω(φ)], from the family's rate (linear velocity of E's origin and
//! angular velocity, both in B). Joint steps are clamped to the joint limits, φ to its interval.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! # use trocar::robot::{Robot, resolve_robot, Side};
//! use trocar::kinematics::{fk, ArmScratch, IkOptions};
//! use trocar::kinematics::ik::{IkScratch, family::{ik_family_start, PoseFamily}};
//! # let Ok(path) = resolve_robot("g1") else { return };
//! let robot = Robot::load(&path).unwrap();
//! let arm = robot.arm(Side::Left);
//! // The poses of E turned by φ about its own x axis, starting from a reachable pose.
//! struct Rolled(Isometry3<f64>);
//! impl PoseFamily for Rolled {
//!     fn pose_and_rate(&self, phi: f64) -> Option<(Isometry3<f64>, Vector3<f64>, Vector3<f64>)> {
//!         let t = self.0 * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi);
//!         Some((t, Vector3::zeros(), t.rotation * Vector3::x()))
//!     }
//! }
//! let q_star = vec![0.2, 0.3, -0.1, 0.8, 0.1, -0.2, 0.3];
//! let family = Rolled(fk(arm, &mut ArmScratch::new(arm), &q_star));
//! let opts = IkOptions { position_tolerance: 1e-4, angle_tolerance: 1e-3, ..IkOptions::default() };
//! // Start near q*, with φ off by 0.3 rad: φ is solved along with q.
//! let q0: Vec<f64> = q_star.iter().map(|v| v + 0.05).collect();
//! let s = ik_family_start(arm, &mut IkScratch::new(arm), &family, (-1.0, 1.0), &q0, 0.3, &opts).unwrap();
//! let reached = fk(arm, &mut ArmScratch::new(arm), &s.q);
//! let want = family.pose_and_rate(s.phi).unwrap().0;
//! let (dp, da) = trocar::geometry::pose_error(&reached, &want);
//! assert!(dp < 1e-4 && da < 1e-3 && (-1.0..=1.0).contains(&s.phi));
//! ```

use super::{residual, IkScratch, IkTarget, STALL_RATIO, STALL_WINDOW};
use crate::kinematics::{fk_all, jacobian, ArmChain};
use crate::linalg::{solve_spd, Square, MAX_DOF};
use nalgebra::{Isometry3, Vector3};

/// A one-parameter family of end-effector targets in the base frame.
pub trait PoseFamily {
    /// ᴮT_E(φ) with the velocity of its origin and its angular velocity by φ (both in B); None where
    /// the family is undefined.
    fn pose_and_rate(&self, phi: f64) -> Option<(Isometry3<f64>, Vector3<f64>, Vector3<f64>)>;
}

/// A converged start: joints, the parameter, and the residuals (m, rad).
#[derive(Debug, Clone, PartialEq)]
pub struct FamilySolution {
    pub q: Vec<f64>,
    pub phi: f64,
    pub position_error: f64,
    pub angle_error: f64,
}

/// The family's target at φ with its Jacobian column −[v; w·ω].
struct At {
    target: IkTarget,
    column: [f64; 6],
}

fn at(family: &dyn PoseFamily, phi: f64, w: f64) -> Option<At> {
    let (pose, v, omega) = family.pose_and_rate(phi)?;
    let mut column = [0.0; 6];
    for k in 0..3 {
        column[k] = -v[k];
        column[3 + k] = -w * omega[k];
    }
    Some(At {
        target: IkTarget::Pose(pose),
        column,
    })
}

/// One LM start from (`q0`, `phi0`) (clamped into the limits and `range`) towards some ᴮT_E(φ),
/// φ ∈ `range` = (lo, hi). Uses `opts`' iterations, tolerances and orientation weight; stalls end
/// the start as in [`super::ik`]. None: did not converge. Leaves `scratch`'s FK at the solution.
pub fn ik_family_start(
    arm: &ArmChain,
    scratch: &mut IkScratch,
    family: &dyn PoseFamily,
    range: (f64, f64),
    q0: &[f64],
    phi0: f64,
    opts: &super::IkOptions,
) -> Option<FamilySolution> {
    let n = arm.dof();
    let m = n + 1;
    assert!(m <= MAX_DOF, "IK supports up to {MAX_DOF} unknowns");
    let w = opts.orientation_weight;
    for (i, q) in scratch.q.iter_mut().enumerate() {
        *q = q0[i].clamp(arm.lower[i], arm.upper[i]);
    }
    let mut phi = phi0.clamp(range.0, range.1);
    let mut cur = at(family, phi, w)?;
    let mut e = [0.0; 6];
    let mut e_try = [0.0; 6];
    fk_all(arm, &mut scratch.fk, &scratch.q);
    let (mut ep, mut ea) = residual(&cur.target, &scratch.fk, w, &mut e);
    let mut cost: f64 = e.iter().map(|v| v * v).sum();
    let mut lambda = 1e-3;
    let mut checkpoint = cost;
    let mut a: Square = [[0.0; MAX_DOF]; MAX_DOF];
    let mut g = [0.0; MAX_DOF];
    for it in 0..opts.max_iterations {
        if ep < opts.position_tolerance && ea < opts.angle_tolerance {
            break;
        }
        if it > 0 && it % STALL_WINDOW == 0 {
            if cost > STALL_RATIO * checkpoint {
                return None;
            }
            checkpoint = cost;
        }
        jacobian(arm, &scratch.fk, &mut scratch.jac);
        let col = |r: usize, c: usize| -> f64 {
            if c < n {
                scratch.jac[(r, c)] * if r >= 3 { w } else { 1.0 }
            } else {
                cur.column[r]
            }
        };
        normal_equations(&col, &e, m, &mut a, &mut g);
        let mut improved = false;
        while lambda < 1e8 {
            let mut aa = a;
            let mut dx = g;
            for i in 0..m {
                aa[i][i] += lambda * (1.0 + a[i][i]);
            }
            if !solve_spd(&mut aa, &mut dx, m) {
                lambda *= 10.0;
                continue;
            }
            let phi_try = (phi + dx[n]).clamp(range.0, range.1);
            let Some(next) = at(family, phi_try, w) else {
                lambda *= 10.0;
                continue;
            };
            for (i, qt) in scratch.q_try.iter_mut().enumerate() {
                *qt = (scratch.q[i] + dx[i]).clamp(arm.lower[i], arm.upper[i]);
            }
            fk_all(arm, &mut scratch.fk, &scratch.q_try);
            let (p2, a2) = residual(&next.target, &scratch.fk, w, &mut e_try);
            let c2: f64 = e_try.iter().map(|v| v * v).sum();
            if c2 < cost {
                std::mem::swap(&mut scratch.q, &mut scratch.q_try);
                (e, cost, ep, ea, phi, cur) = (e_try, c2, p2, a2, phi_try, next);
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        // An accepted trial was the last FK, so the scratch is at q.
        if !improved {
            return None;
        }
    }
    (ep < opts.position_tolerance && ea < opts.angle_tolerance).then(|| FamilySolution {
        q: scratch.q.clone(),
        phi,
        position_error: ep,
        angle_error: ea,
    })
}

/// AᵀA (m × m) and Aᵀe of the 6 × m matrix given by `col(row, column)`.
fn normal_equations(
    col: &dyn Fn(usize, usize) -> f64,
    e: &[f64; 6],
    m: usize,
    a: &mut Square,
    g: &mut [f64; MAX_DOF],
) {
    let mut jm = [[0.0; MAX_DOF]; 6];
    for (r, row) in jm.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate().take(m) {
            *v = col(r, c);
        }
    }
    for i in 0..m {
        g[i] = (0..6).map(|r| jm[r][i] * e[r]).sum();
        for k in 0..=i {
            let s: f64 = (0..6).map(|r| jm[r][i] * jm[r][k]).sum();
            a[i][k] = s;
            a[k][i] = s;
        }
    }
}
