//! Forward kinematics of an [`ArmChain`]: base_from_ee and every joint frame.

use super::chain::{ArmChain, Axis, Frame, Segment};
use nalgebra::{Isometry3, Matrix3, Vector3};

/// Per-thread FK scratch: the frame of every actuated joint (after its motion) in the base frame.
#[derive(Debug, Clone)]
pub struct ArmScratch {
    pub frames: Vec<Frame>,
    pub base_from_ee: Frame,
}

impl ArmScratch {
    pub fn new(arm: &ArmChain) -> Self {
        ArmScratch {
            frames: vec![Frame::IDENTITY; arm.dof()],
            base_from_ee: Frame::IDENTITY,
        }
    }
}

/// `prev * origin * motion(q)` for one segment, given sin/cos of the joint value.
///
/// The rotation of `origin` is the identity for most URDF joints; then the joint rotation only mixes
/// two columns of `prev.r` (12 multiplications instead of a 3×3 product).
#[inline(always)]
fn step(prev: &Frame, seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    let o = &seg.origin;
    let p = prev.p + prev.r * o.p;
    let base = if seg.rot_identity {
        prev.r
    } else {
        prev.r * o.r
    };
    if seg.prismatic {
        return Frame {
            r: base,
            p: p + base * (seg.axis.vector() * (seg.sign * q)),
        };
    }
    let s = s * seg.sign;
    let (c0, c1, c2) = (base.column(0), base.column(1), base.column(2));
    let r = match seg.axis {
        // Columns of B * Rx(q): (b0, c b1 + s b2, c b2 - s b1), and likewise for y and z.
        Axis::X => Matrix3::from_columns(&[c0.into(), c1 * c + c2 * s, c2 * c - c1 * s]),
        Axis::Y => Matrix3::from_columns(&[c0 * c - c2 * s, c1.into(), c0 * s + c2 * c]),
        Axis::Z => Matrix3::from_columns(&[c0 * c + c1 * s, c1 * c - c0 * s, c2.into()]),
        Axis::General(a) => {
            let k = a.cross_matrix();
            base * (Matrix3::identity() + k * s + k * k * (1.0 - c))
        }
    };
    Frame { r, p }
}

/// FK with precomputed `(sin q_i, cos q_i)` (stratified grids reuse them); fills `scratch`.
#[inline]
pub fn fk_sincos(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64], sc: &[(f64, f64)]) -> Frame {
    let mut t = Frame::IDENTITY;
    for (i, seg) in arm.segs.iter().enumerate() {
        let (s, c) = sc[i];
        t = step(&t, seg, q[i], s, c);
        scratch.frames[i] = t;
    }
    let ee = t.mul(&arm.last_to_ee);
    scratch.base_from_ee = ee;
    ee
}

/// Incremental FK for samplers that vary joints depth-first: sets `scratch.frames[i]` from
/// `scratch.frames[i - 1]` (identity for `i = 0`) and joint `i` at value `q` with `(s, c)` =
/// (sin q, cos q) (ignored for prismatic joints). Frames below `i` must be current.
#[inline]
pub fn fk_joint(arm: &ArmChain, scratch: &mut ArmScratch, i: usize, q: f64, s: f64, c: f64) {
    let prev = if i == 0 {
        Frame::IDENTITY
    } else {
        scratch.frames[i - 1]
    };
    scratch.frames[i] = step(&prev, &arm.segs[i], q, s, c);
}

/// Completes [`fk_joint`]: base_from_ee from the last joint frame (also stored in `scratch`).
#[inline]
pub fn fk_finish(arm: &ArmChain, scratch: &mut ArmScratch) -> Frame {
    let ee = scratch.frames[arm.dof() - 1].mul(&arm.last_to_ee);
    scratch.base_from_ee = ee;
    ee
}

/// FK of every joint frame and the end-effector; returns base_from_ee.
///
/// ```
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # use trocar::kinematics::{fk_all, ArmScratch};
/// # let Ok(path) = resolve_robot("g1") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let arm = robot.arm(Side::Left);
/// let mut scratch = ArmScratch::new(arm);
/// let base_from_ee = fk_all(arm, &mut scratch, &vec![0.0; arm.dof()]);
/// assert!(base_from_ee.p.y > 0.0); // the left hand is on the left (+y)
/// ```
#[inline]
pub fn fk_all(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64]) -> Frame {
    debug_assert_eq!(q.len(), arm.dof());
    let n = arm.segs.len();
    if n > MAX_FAST_DOF {
        let sc: Vec<(f64, f64)> = q.iter().map(|&v| super::trig::sin_cos(v)).collect();
        return fk_sincos(arm, scratch, q, &sc);
    }
    // All sines and cosines first: a branch-free loop the compiler can vectorise.
    let mut s = [0.0; MAX_FAST_DOF];
    let mut c = [1.0; MAX_FAST_DOF];
    for ((si, ci), &v) in s.iter_mut().zip(c.iter_mut()).zip(q) {
        (*si, *ci) = super::trig::sin_cos(v);
    }
    let mut t = Frame::IDENTITY;
    for (i, (seg, f)) in arm.segs.iter().zip(scratch.frames.iter_mut()).enumerate() {
        t = step(&t, seg, q[i], s[i], c[i]);
        *f = t;
    }
    let ee = t.mul(&arm.last_to_ee);
    scratch.base_from_ee = ee;
    ee
}

/// base_from_ee only (no per-joint frames stored): the cheapest pose query.
///
/// ```
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # use trocar::kinematics::{fk_all, fk_ee, ArmScratch};
/// # let Ok(path) = resolve_robot("h1_2") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let arm = robot.arm(Side::Right);
/// let q = [0.1, -0.2, 0.3, 0.9, 0.2, 0.1, -0.3];
/// let a = fk_ee(arm, &q);
/// let b = fk_all(arm, &mut ArmScratch::new(arm), &q);
/// assert!((a.p - b.p).norm() < 1e-15 && (a.r - b.r).norm() < 1e-15);
/// ```
pub fn fk_ee(arm: &ArmChain, q: &[f64]) -> Frame {
    let n = arm.segs.len();
    assert!(
        n <= MAX_FAST_DOF && q.len() == n,
        "fk_ee: {} joints given for a {n}-joint chain",
        q.len()
    );
    let mut s = [0.0; MAX_FAST_DOF];
    let mut c = [1.0; MAX_FAST_DOF];
    for ((si, ci), &v) in s.iter_mut().zip(c.iter_mut()).zip(q) {
        (*si, *ci) = super::trig::sin_cos(v);
    }
    let mut t = Frame::IDENTITY;
    for (i, seg) in arm.segs.iter().enumerate() {
        t = step(&t, seg, q[i], s[i], c[i]);
    }
    t.mul(&arm.last_to_ee)
}

/// Chains up to this many joints use the stack-only FK path.
const MAX_FAST_DOF: usize = 8;

/// base_from_ee as an isometry.
pub fn fk(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64]) -> Isometry3<f64> {
    fk_all(arm, scratch, q).to_iso()
}

/// World position of joint `i`'s origin and its world axis, from a filled scratch.
#[inline]
pub(crate) fn joint_axis(
    arm: &ArmChain,
    scratch: &ArmScratch,
    i: usize,
) -> (Vector3<f64>, Vector3<f64>) {
    let f = &scratch.frames[i];
    (f.p, f.r * arm.axis(i))
}
