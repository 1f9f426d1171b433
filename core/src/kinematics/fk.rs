//! Forward kinematics of an [`ArmChain`]: base_from_ee and every joint frame.

use super::chain::{ArmChain, Axis, Frame, Segment};
use super::trig::LANES;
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

/// `prev * origin * motion(q)` for one segment, given sin/cos of the turning angle θ
/// (θ = sign·q + offset; ignored for prismatic joints).
///
/// The rotation of `origin` is the identity for most URDF joints (and for those whose origin turns
/// about the joint axis, folded into θ); then the joint rotation only mixes two columns of
/// `prev.r` (12 multiplications instead of a 3×3 product).
#[inline(always)]
fn step(prev: &Frame, seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    let o = &seg.origin;
    let p = prev.p + prev.r * o.p;
    let base = if seg.rot_identity {
        prev.r
    } else {
        prev.r * o.r
    };
    turn(base, p, seg, q, s, c)
}

/// The first segment: the previous frame is the base itself, so `origin` is taken as it is.
#[inline(always)]
fn step_first(seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    turn(seg.origin.r, seg.origin.p, seg, q, s, c)
}

/// The frame `(base, p)` moved by the joint of `seg`.
#[inline(always)]
fn turn(base: Matrix3<f64>, p: Vector3<f64>, seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    if seg.prismatic {
        return Frame {
            r: base,
            p: p + base * (seg.axis.vector() * (seg.sign * q)),
        };
    }
    let (c0, c1, c2) = (base.column(0), base.column(1), base.column(2));
    let r = match seg.axis {
        // Columns of B * Rx(θ): (b0, c b1 + s b2, c b2 - s b1), and likewise for y and z.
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

/// `step` for segment `i`, with the identity as the frame before the first one.
#[inline(always)]
fn step_at(i: usize, prev: &Frame, seg: &Segment, q: f64, s: f64, c: f64) -> Frame {
    if i == 0 {
        step_first(seg, q, s, c)
    } else {
        step(prev, seg, q, s, c)
    }
}

/// FK with precomputed `(sin q_i, cos q_i)` (stratified grids reuse them); fills `scratch`.
#[inline]
pub fn fk_sincos(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64], sc: &[(f64, f64)]) -> Frame {
    let mut t = Frame::IDENTITY;
    for (i, seg) in arm.segs.iter().enumerate() {
        let (s, c) = seg.angle_sc(sc[i].0, sc[i].1);
        t = step_at(i, &t, seg, q[i], s, c);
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
    let seg = &arm.segs[i];
    let (s, c) = seg.angle_sc(s, c);
    scratch.frames[i] = if i == 0 {
        step_first(seg, q, s, c)
    } else {
        step(&scratch.frames[i - 1], seg, q, s, c)
    };
}

/// Completes [`fk_joint`]: base_from_ee from the last joint frame (also stored in `scratch`).
#[inline]
pub(crate) fn fk_finish(arm: &ArmChain, scratch: &mut ArmScratch) -> Frame {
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
    #[cfg(target_arch = "x86_64")]
    if simd::wide() {
        // SAFETY: the CPU has AVX2 (checked at run time).
        return unsafe { simd::fk_all_wide(arm, scratch, q) };
    }
    fk_all_body(arm, scratch, q)
}

/// [`fk_all`] for chains of at most [`MAX_FAST_DOF`] joints: stack only, sines and cosines first
/// in one vectorised batch.
#[inline(always)]
fn fk_all_body(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64]) -> Frame {
    let (s, c) = angles_sin_cos(arm, q);
    let mut t = step_first(&arm.segs[0], q[0], s[0], c[0]);
    scratch.frames[0] = t;
    for (i, (seg, f)) in arm
        .segs
        .iter()
        .zip(scratch.frames.iter_mut())
        .enumerate()
        .skip(1)
    {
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
    #[cfg(target_arch = "x86_64")]
    if simd::wide() {
        // SAFETY: the CPU has AVX2 (checked at run time).
        return unsafe { simd::fk_ee_wide(arm, q) };
    }
    fk_ee_body(arm, q)
}

#[inline(always)]
fn fk_ee_body(arm: &ArmChain, q: &[f64]) -> Frame {
    let (s, c) = angles_sin_cos(arm, q);
    let mut t = step_first(&arm.segs[0], q[0], s[0], c[0]);
    for (i, seg) in arm.segs.iter().enumerate().skip(1) {
        t = step(&t, seg, q[i], s[i], c[i]);
    }
    t.mul(&arm.last_to_ee)
}

/// The FK bodies compiled a second time for CPUs with AVX2 (four f64 lanes instead of SSE2's
/// two), chosen at run time: the build itself stays baseline x86-64. Without FMA the wide code
/// does the same IEEE operations in the same order, so both give bit-identical results.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{ArmChain, ArmScratch, Frame};

    /// Whether to take the AVX2 path (`TROCAR_NO_SIMD=1` forces the baseline, for comparison).
    #[inline(always)]
    pub(super) fn wide() -> bool {
        use std::sync::OnceLock;
        static WIDE: OnceLock<bool> = OnceLock::new();
        *WIDE.get_or_init(|| {
            std::is_x86_feature_detected!("avx2") && std::env::var_os("TROCAR_NO_SIMD").is_none()
        })
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn fk_all_wide(arm: &ArmChain, scratch: &mut ArmScratch, q: &[f64]) -> Frame {
        super::fk_all_body(arm, scratch, q)
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn fk_ee_wide(arm: &ArmChain, q: &[f64]) -> Frame {
        super::fk_ee_body(arm, q)
    }

    /// The baseline path, for the equality test.
    #[cfg(test)]
    pub(super) fn fk_ee_narrow(arm: &ArmChain, q: &[f64]) -> Frame {
        super::fk_ee_body(arm, q)
    }
}

/// (sin θ_i, cos θ_i) of every joint's turning angle (up to [`LANES`] joints; zero-padded).
#[inline(always)]
fn angles_sin_cos(arm: &ArmChain, q: &[f64]) -> ([f64; LANES], [f64; LANES]) {
    let mut x = [0.0; LANES];
    let coef = arm.angle_sign.iter().zip(&arm.angle_offset);
    for ((xi, &v), (sign, offset)) in x.iter_mut().zip(q).zip(coef) {
        *xi = sign * v + offset;
    }
    super::trig::sin_cos_lanes(&x)
}

/// Chains up to this many joints use the stack-only FK path.
const MAX_FAST_DOF: usize = LANES;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{resolve_robot, Robot, Side};
    use rand::{Rng, SeedableRng};

    /// The AVX2 path and the baseline path agree to the bit (no FMA: the same operations).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn wide_and_narrow_paths_are_bit_identical() {
        if !std::is_x86_feature_detected!("avx2") {
            eprintln!("skipped: no AVX2 on this CPU");
            return;
        }
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        for name in ["g1", "h1", "h1_2"] {
            let robot = Robot::load(&resolve_robot(name).unwrap()).unwrap();
            for side in [Side::Left, Side::Right] {
                let arm = robot.arm(side);
                let mut scratch = ArmScratch::new(arm);
                for _ in 0..2000 {
                    // Beyond the limits too: every quadrant of the angle reduction.
                    let q: Vec<f64> = (0..arm.dof())
                        .map(|_| rng.random_range(-7.0..7.0))
                        .collect();
                    let narrow = simd::fk_ee_narrow(arm, &q);
                    // SAFETY: AVX2 checked above.
                    let wide = unsafe { simd::fk_ee_wide(arm, &q) };
                    // SAFETY: AVX2 checked above.
                    let all = unsafe { simd::fk_all_wide(arm, &mut scratch, &q) };
                    let bits = |f: &Frame| {
                        let mut v: Vec<u64> = f.r.iter().map(|x| x.to_bits()).collect();
                        v.extend(f.p.iter().map(|x| x.to_bits()));
                        v
                    };
                    assert_eq!(bits(&narrow), bits(&wide), "{name} {side} q={q:?}");
                    assert_eq!(bits(&narrow), bits(&all), "{name} {side} q={q:?}");
                }
            }
        }
    }
}
