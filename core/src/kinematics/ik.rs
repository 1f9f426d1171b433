//! Numeric inverse kinematics: Levenberg–Marquardt on the weighted pose error with joint-limit
//! clamping and seeded random restarts. Returns the distinct solutions found; none is an outcome.
//! [`family`]: the same LM with one free parameter of the target (E reaches some pose of a family).

use super::chain::ArmChain;
use super::fk::{fk_all, ArmScratch};
use super::jacobian::jacobian;
use crate::linalg::{solve_spd, Square, MAX_DOF};
use nalgebra::{Isometry3, Matrix6xX, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

pub mod family;

/// What the end-effector must reach, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// Position and orientation of E.
    Pose(Isometry3<f64>),
    /// Position of E only.
    Position(Vector3<f64>),
}

/// Solver settings. Defaults suit 4- to 7-DoF humanoid arms.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IkOptions {
    /// Stop after this many distinct accepted solutions.
    pub max_solutions: usize,
    /// Seeds tried (given seeds first, then uniform random within limits).
    pub max_attempts: usize,
    /// LM iterations per attempt.
    pub max_iterations: usize,
    /// Converged when the position error is below this (m) ...
    pub position_tolerance: f64,
    /// ... and the orientation error below this (rad).
    pub angle_tolerance: f64,
    /// Metres per radian when weighing orientation against position error.
    pub orientation_weight: f64,
    /// Two solutions are distinct when some joint differs by more than this (rad or m).
    pub distinct_threshold: f64,
    /// Seed of the random restarts (the solver is deterministic for a given seed).
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            max_solutions: 1,
            max_attempts: 128,
            max_iterations: 80,
            position_tolerance: 1e-5,
            angle_tolerance: 1e-4,
            orientation_weight: 0.3,
            distinct_threshold: 1e-2,
            seed: 0x7ec0_a11c,
        }
    }
}

/// One IK solution with its residuals (checked by FK).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IkSolution {
    pub q: Vec<f64>,
    pub position_error: f64,
    pub angle_error: f64,
}

/// Result of an IK call: an empty `solutions` means "not found" (unreachable or did not converge).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct IkOutcome {
    pub solutions: Vec<IkSolution>,
    pub attempts: usize,
    pub iterations: usize,
}

/// Per-thread IK scratch (no allocation inside the solve loop).
#[derive(Debug, Clone)]
pub struct IkScratch {
    fk: ArmScratch,
    jac: Matrix6xX<f64>,
    q: Vec<f64>,
    q_try: Vec<f64>,
}

impl IkScratch {
    pub fn new(arm: &ArmChain) -> Self {
        IkScratch {
            fk: ArmScratch::new(arm),
            jac: Matrix6xX::zeros(arm.dof()),
            q: vec![0.0; arm.dof()],
            q_try: vec![0.0; arm.dof()],
        }
    }
}

/// Every this many iterations the cost must have dropped by STALL_RATIO, or the attempt restarts.
const STALL_WINDOW: usize = 8;
const STALL_RATIO: f64 = 0.25;

/// Weighted residual e (6 entries; 3 used for position-only) and its errors (m, rad).
#[inline]
fn residual(target: &IkTarget, s: &ArmScratch, w: f64, e: &mut [f64; 6]) -> (f64, f64) {
    let ee = &s.base_from_ee;
    match target {
        IkTarget::Position(p) => {
            let d = p - ee.p;
            e[..3].copy_from_slice(d.as_slice());
            e[3..].fill(0.0);
            (d.norm(), 0.0)
        }
        IkTarget::Pose(t) => {
            let d = t.translation.vector - ee.p;
            let rt = t.rotation.to_rotation_matrix();
            let rerr = Rotation3::from_matrix_unchecked(rt.matrix() * ee.r.transpose());
            let ax = rerr.scaled_axis();
            e[..3].copy_from_slice(d.as_slice());
            for k in 0..3 {
                e[3 + k] = w * ax[k];
            }
            (d.norm(), ax.norm())
        }
    }
}

/// Inverse kinematics for `target` (in the base frame).
///
/// `seeds` are tried first (e.g. representative configurations from a capability map), then
/// random configurations. `accept` filters converged solutions (e.g. rejects self-collisions);
/// rejected ones do not count towards `max_solutions`.
///
/// ```
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # use trocar::kinematics::{fk, ik, ArmScratch, IkOptions, IkTarget};
/// # use trocar::kinematics::ik::IkScratch;
/// # let Ok(path) = resolve_robot("g1") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let arm = robot.arm(Side::Left);
/// let q0 = vec![0.2, 0.3, -0.1, 0.8, 0.1, -0.2, 0.3];
/// let target = fk(arm, &mut ArmScratch::new(arm), &q0);
/// let out = ik(arm, &mut IkScratch::new(arm), &IkTarget::Pose(target), &IkOptions::default(), &[], &mut |_| true);
/// let q = &out.solutions[0].q;
/// let (dp, da) = trocar::geometry::pose_error(&fk(arm, &mut ArmScratch::new(arm), q), &target);
/// assert!(dp < 1e-4 && da < 1e-3);
/// ```
pub fn ik(
    arm: &ArmChain,
    scratch: &mut IkScratch,
    target: &IkTarget,
    opts: &IkOptions,
    seeds: &[&[f64]],
    accept: &mut dyn FnMut(&[f64]) -> bool,
) -> IkOutcome {
    let n = arm.dof();
    assert!(n <= MAX_DOF, "IK supports up to {MAX_DOF} joints");
    let mut out = IkOutcome::default();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let w = opts.orientation_weight;
    let rows = if matches!(target, IkTarget::Position(_)) {
        3
    } else {
        6
    };
    let mut e = [0.0; 6];
    let mut e_try = [0.0; 6];
    let mut a: Square = [[0.0; MAX_DOF]; MAX_DOF];
    let mut g = [0.0; MAX_DOF];
    for attempt in 0..opts.max_attempts {
        out.attempts = attempt + 1;
        // Seed.
        if let Some(seed) = seeds.get(attempt) {
            for i in 0..n {
                scratch.q[i] = seed[i].clamp(arm.lower[i], arm.upper[i]);
            }
        } else {
            for i in 0..n {
                scratch.q[i] = rng.random_range(arm.lower[i]..=arm.upper[i]);
            }
        }
        fk_all(arm, &mut scratch.fk, &scratch.q);
        let (mut ep, mut ea) = residual(target, &scratch.fk, w, &mut e);
        let mut cost: f64 = e.iter().map(|v| v * v).sum();
        let mut lambda = 1e-3;
        let mut converged = false;
        let mut checkpoint = cost;
        for it in 0..opts.max_iterations {
            // Restart early when progress stalls (local minimum, limits): cheaper than grinding on.
            if it > 0 && it % STALL_WINDOW == 0 {
                if cost > STALL_RATIO * checkpoint {
                    break;
                }
                checkpoint = cost;
            }
            if ep < opts.position_tolerance && ea < opts.angle_tolerance {
                converged = true;
                break;
            }
            out.iterations += 1;
            jacobian(arm, &scratch.fk, &mut scratch.jac);
            let jac = &mut scratch.jac;
            for c in 0..n {
                for r in 3..6 {
                    jac[(r, c)] *= w;
                }
            }
            // Normal equations (JᵀJ + λ diag) dq = Jᵀ e.
            for i in 0..n {
                let mut gi = 0.0;
                for r in 0..rows {
                    gi += jac[(r, i)] * e[r];
                }
                g[i] = gi;
                for k in 0..=i {
                    let mut s = 0.0;
                    for r in 0..rows {
                        s += jac[(r, i)] * jac[(r, k)];
                    }
                    a[i][k] = s;
                    a[k][i] = s;
                }
            }
            let mut improved = false;
            while lambda < 1e8 {
                let mut aa = a;
                let mut dq = g;
                for i in 0..n {
                    aa[i][i] += lambda * (1.0 + a[i][i]);
                }
                if !solve_spd(&mut aa, &mut dq, n) {
                    lambda *= 10.0;
                    continue;
                }
                for (i, qt) in scratch.q_try.iter_mut().enumerate() {
                    *qt = (scratch.q[i] + dq[i]).clamp(arm.lower[i], arm.upper[i]);
                }
                fk_all(arm, &mut scratch.fk, &scratch.q_try);
                let (p2, a2) = residual(target, &scratch.fk, w, &mut e_try);
                let c2: f64 = e_try.iter().map(|v| v * v).sum();
                if c2 < cost {
                    std::mem::swap(&mut scratch.q, &mut scratch.q_try);
                    e = e_try;
                    cost = c2;
                    ep = p2;
                    ea = a2;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break; // stuck in a local minimum or at the limits: restart
            }
        }
        if !converged && ep < opts.position_tolerance && ea < opts.angle_tolerance {
            converged = true;
        }
        if !converged {
            continue;
        }
        // Leave scratch.fk at q for callers that read it.
        fk_all(arm, &mut scratch.fk, &scratch.q);
        let q = &scratch.q;
        let distinct = out.solutions.iter().all(|s| {
            s.q.iter()
                .zip(q)
                .any(|(a, b)| (a - b).abs() > opts.distinct_threshold)
        });
        if distinct && accept(q) {
            out.solutions.push(IkSolution {
                q: q.clone(),
                position_error: ep,
                angle_error: ea,
            });
            if out.solutions.len() >= opts.max_solutions {
                break;
            }
        }
    }
    out
}
