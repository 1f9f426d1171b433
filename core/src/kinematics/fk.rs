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

/// `origin * motion(q)` for one segment, given sin/cos of the (signed) joint value.
#[inline(always)]
fn seg_frame(seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    let o = &seg.origin;
    if seg.prismatic {
        let d = seg.axis.vector() * (seg.sign * q);
        return Frame {
            r: o.r,
            p: o.p + o.r * d,
        };
    }
    let s = s * seg.sign;
    let r = match seg.axis {
        // Columns of O * Rx(q): (o0, c o1 + s o2, -s o1 + c o2), and likewise for y and z.
        Axis::X => {
            let (c0, c1, c2) = (o.r.column(0), o.r.column(1), o.r.column(2));
            Matrix3::from_columns(&[c0.into(), c1 * c + c2 * s, c2 * c - c1 * s])
        }
        Axis::Y => {
            let (c0, c1, c2) = (o.r.column(0), o.r.column(1), o.r.column(2));
            Matrix3::from_columns(&[c0 * c - c2 * s, c1.into(), c0 * s + c2 * c])
        }
        Axis::Z => {
            let (c0, c1, c2) = (o.r.column(0), o.r.column(1), o.r.column(2));
            Matrix3::from_columns(&[c0 * c + c1 * s, c1 * c - c0 * s, c2.into()])
        }
        Axis::General(a) => {
            let k = a.cross_matrix();
            o.r * (Matrix3::identity() + k * s + k * k * (1.0 - c))
        }
    };
    Frame { r, p: o.p }
}

/// FK with precomputed `(sin q_i, cos q_i)` (stratified grids reuse them); fills `scratch`.
#[inline]
pub fn fk_sincos(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64], sc: &[(f64, f64)]) -> Frame {
    let mut t = Frame::IDENTITY;
    for (i, seg) in arm.segs.iter().enumerate() {
        let (s, c) = sc[i];
        t = t.mul(&seg_frame(seg, q[i], s, c));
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
    let f = seg_frame(&arm.segs[i], q, s, c);
    scratch.frames[i] = if i == 0 { f } else { scratch.frames[i - 1].mul(&f) };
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
    let mut t = Frame::IDENTITY;
    for (i, seg) in arm.segs.iter().enumerate() {
        let (s, c) = if seg.prismatic { (0.0, 1.0) } else { super::trig::sin_cos(q[i]) };
        t = t.mul(&seg_frame(seg, q[i], s, c));
        scratch.frames[i] = t;
    }
    let ee = t.mul(&arm.last_to_ee);
    scratch.base_from_ee = ee;
    ee
}

/// base_from_ee as an isometry.
pub fn fk(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64]) -> Isometry3<f64> {
    fk_all(arm, scratch, q).to_iso()
}

/// World position of joint `i`'s origin and its world axis, from a filled scratch.
#[inline]
pub(crate) fn joint_axis(arm: &ArmChain, scratch: &ArmScratch, i: usize) -> (Vector3<f64>, Vector3<f64>) {
    let f = &scratch.frames[i];
    (f.p, f.r * arm.axis(i))
}
