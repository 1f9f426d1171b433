//! Tool-tip targets of a port (reference Sec. IV-C: "sample N tool-tip poses uniformly in the cone, map
//! each to a tool-base target via eq. G_T0_star"), their RCM candidates and the statistics of
//! candidates per target.
//!
//! Tip poses, for a cone with apex at the RCM `c` and a tip position `p` uniform in the cone
//! ([`Cone::sample_point`]):
//! - **endoscope**: the shaft lies on the line from `c` through `p` (the tool base at `p − L·d`,
//!   `d = (p − c)/|p − c|`), the roll about it uniform in [0, 2π); the tip frame is the endoscope's
//!   rigid tip on that shaft (tip x = d for a 0° scope). These targets satisfy g_rcm = 0 by construction.
//! - **wristed tool**: wrist joints uniform within their limits, then the shaft direction and insertion
//!   that put the tip at `p` with the shaft through `c` (`|λ e_x + w(q)| = |p − c|` for the RCM-to-pitch
//!   distance λ), and a uniform roll about `d`: the tip orientation is within the wrist's range about
//!   the shaft. Wrist draws whose insertion leaves `[s_min, s_max]` are redrawn (`p` is kept, so
//!   positions stay uniform).
//!
//! ```
//! use trocar::task::{procedure::Procedure, rcm::RcmOptions, targets::{sample_targets, SampleOptions}};
//! let p = Procedure::load_named("cholecystectomy").unwrap();
//! let port = &p.placed(0.8).unwrap().ports[0];
//! let set = sample_targets(&port.cone, p.tool_of(1).unwrap(), &SampleOptions { n: 100, seed: 1, rcm: RcmOptions { roll_samples: 12 } }).unwrap();
//! assert!(set.stats.mean > 1.0); // the wristed tool: several tool-base rolls per target
//! assert!(set.stats.max_fk_position_error < 1e-9 && set.stats.max_rcm_error < 1e-9);
//! ```

use super::cone::Cone;
use super::perpendicular_basis;
use super::rcm::{candidate_tip, g_rcm, insertion, rcm_candidates, RcmCandidate, RcmOptions};
use super::tool::{Tool, ToolKind, WRIST_DOF};
use super::TaskError;
use crate::geometry::pose_error;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::{PI, TAU};

/// Wrist redraws per tip position before giving up.
const MAX_WRIST_DRAWS: usize = 1000;

/// One tip target with its RCM-compliant tool-base poses.
#[derive(Debug, Clone, PartialEq)]
pub struct TipTarget {
    pub world_from_tip: Isometry3<f64>,
    pub candidates: Vec<RcmCandidate>,
}

/// How many targets, from which seed, and how to invert them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleOptions {
    pub n: usize,
    pub seed: u64,
    pub rcm: RcmOptions,
}

/// Candidates per target, and the verification of every candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateStats {
    pub targets: usize,
    pub candidates: usize,
    pub min: usize,
    pub max: usize,
    pub mean: f64,
    /// Targets with no candidate.
    pub without_candidate: usize,
    /// `histogram[k]` = number of targets with exactly k candidates.
    pub histogram: Vec<usize>,
    /// Largest ‖p_tip(FK) − p_tip*‖ (m) and rotation angle (rad) over all candidates.
    pub max_fk_position_error: f64,
    pub max_fk_angle_error: f64,
    /// Largest ‖g_rcm‖ over all candidates (m).
    pub max_rcm_error: f64,
    /// Candidates whose insertion or joints violate the tool's ranges (must be 0).
    pub out_of_range: usize,
}

/// Targets and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSet {
    pub targets: Vec<TipTarget>,
    pub stats: CandidateStats,
}

/// One tip pose for `tool` in `cone` (apex = RCM), as described in the module docs.
pub fn sample_tip_pose<R: Rng + ?Sized>(
    cone: &Cone,
    tool: &Tool,
    rng: &mut R,
) -> Result<Isometry3<f64>, TaskError> {
    let c = cone.apex;
    let p = cone.sample_point(rng);
    let rho = (p - c).norm();
    if rho < 1e-9 {
        return Err(TaskError::Sampling(
            "a cone point coincides with the RCM (r_min = 0)".into(),
        ));
    }
    let dir = Unit::new_unchecked((p - c) / rho);
    let roll = UnitQuaternion::from_axis_angle(&dir, TAU * rng.random::<f64>());
    let [s0, s1] = tool.insertion_range;
    match &tool.kind {
        ToolKind::Endoscope { .. } => {
            let s = tool.shaft_length - rho;
            if !(s0..=s1).contains(&s) {
                return Err(TaskError::Sampling(format!(
                    "the cone point at {rho:.4} m from the RCM needs insertion {s:.4} m, outside tool '{}' range [{s0}, {s1}]",
                    tool.name
                )));
            }
            let rot = roll * rotation_between(&Vector3::x_axis(), &dir);
            let world_from_t0 = Isometry3::from_parts(
                Translation3::from(p - dir.into_inner() * tool.shaft_length),
                rot,
            );
            Ok(world_from_t0 * tool.t0_from_tip(&[])?)
        }
        ToolKind::Wristed(wrist) => {
            for _ in 0..MAX_WRIST_DRAWS {
                let q: [f64; WRIST_DOF] = std::array::from_fn(|i| {
                    wrist.lower[i] + (wrist.upper[i] - wrist.lower[i]) * rng.random::<f64>()
                });
                // Tip position relative to the pitch axis, in t0 axes.
                let w = wrist.fk(&q).translation.vector;
                let disc = rho * rho - w.y * w.y - w.z * w.z;
                if disc < 0.0 {
                    continue;
                }
                // λ: distance from the RCM to the pitch axis, so that |λ e_x + w| = ρ.
                let lambda = -w.x + disc.sqrt();
                let s = tool.shaft_length - lambda;
                if lambda <= 0.0 || s < s0 || s > s1 {
                    continue;
                }
                let v = Vector3::new(lambda, 0.0, 0.0) + w;
                let rot = roll * rotation_between(&Unit::new_normalize(v), &dir);
                let world_from_t0 =
                    Isometry3::from_parts(Translation3::from(c - rot * Vector3::x() * s), rot);
                return Ok(world_from_t0 * tool.t0_from_tip(&q)?);
            }
            Err(TaskError::Sampling(format!(
                "no wrist configuration of tool '{}' puts the tip {rho:.4} m from the RCM within insertion [{s0}, {s1}]",
                tool.name
            )))
        }
    }
}

/// The smallest rotation taking `a` to `b` (a half turn about a perpendicular axis when opposite).
fn rotation_between(a: &Unit<Vector3<f64>>, b: &Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between_axis(a, b).unwrap_or_else(|| {
        let (m1, _) = perpendicular_basis(a);
        UnitQuaternion::from_axis_angle(&Unit::new_normalize(m1), PI)
    })
}

/// `n` tip targets in `cone` for `tool` (deterministic for the seed), each inverted by
/// [`rcm_candidates`] through the cone apex, and the statistics.
pub fn sample_targets(
    cone: &Cone,
    tool: &Tool,
    opts: &SampleOptions,
) -> Result<TargetSet, TaskError> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let mut targets = Vec::with_capacity(opts.n);
    for _ in 0..opts.n {
        let world_from_tip = sample_tip_pose(cone, tool, &mut rng)?;
        let candidates = rcm_candidates(tool, &world_from_tip, &cone.apex, &opts.rcm);
        targets.push(TipTarget {
            world_from_tip,
            candidates,
        });
    }
    let stats = candidate_stats(tool, &cone.apex, &targets);
    Ok(TargetSet { targets, stats })
}

/// How well a candidate meets eqs. tip_consistency, g_rcm and rcm_insertion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateCheck {
    pub fk_position_error: f64,
    pub fk_angle_error: f64,
    pub rcm_error: f64,
    /// Insertion and joints within the tool's ranges.
    pub in_range: bool,
}

/// Recompute a candidate from scratch: ᵂT_t0 · FK(q) against the target, g_rcm, insertion and limits.
pub fn verify_candidate(
    tool: &Tool,
    world_from_tip: &Isometry3<f64>,
    world_p_rcm: &Vector3<f64>,
    cand: &RcmCandidate,
) -> Result<CandidateCheck, TaskError> {
    let fk = cand.world_from_t0 * tool.t0_from_tip(&cand.joints)?;
    let (dp, da) = pose_error(&fk, &candidate_tip(tool, world_from_tip, cand));
    let s = insertion(&cand.world_from_t0, world_p_rcm);
    let [s0, s1] = tool.insertion_range;
    let limits_ok = tool
        .wrist()
        .is_none_or(|w| w.within_limits(&[cand.joints[0], cand.joints[1], cand.joints[2]], 0.0));
    Ok(CandidateCheck {
        fk_position_error: dp,
        fk_angle_error: da,
        rcm_error: g_rcm(&cand.world_from_t0, world_p_rcm).norm(),
        in_range: limits_ok && s >= s0 && s <= s1,
    })
}

/// Statistics over targets, verifying every candidate with [`verify_candidate`].
pub(crate) fn candidate_stats(
    tool: &Tool,
    world_p_rcm: &Vector3<f64>,
    targets: &[TipTarget],
) -> CandidateStats {
    let counts: Vec<usize> = targets.iter().map(|t| t.candidates.len()).collect();
    let max = counts.iter().copied().max().unwrap_or(0);
    let mut histogram = vec![0; max + 1];
    for &c in &counts {
        histogram[c] += 1;
    }
    let mut stats = CandidateStats {
        targets: targets.len(),
        candidates: counts.iter().sum(),
        min: counts.iter().copied().min().unwrap_or(0),
        max,
        mean: if targets.is_empty() {
            0.0
        } else {
            counts.iter().sum::<usize>() as f64 / targets.len() as f64
        },
        without_candidate: histogram[0],
        histogram,
        max_fk_position_error: 0.0,
        max_fk_angle_error: 0.0,
        max_rcm_error: 0.0,
        out_of_range: 0,
    };
    for t in targets {
        for c in &t.candidates {
            match verify_candidate(tool, &t.world_from_tip, world_p_rcm, c) {
                Ok(check) => {
                    stats.max_fk_position_error =
                        stats.max_fk_position_error.max(check.fk_position_error);
                    stats.max_fk_angle_error = stats.max_fk_angle_error.max(check.fk_angle_error);
                    stats.max_rcm_error = stats.max_rcm_error.max(check.rcm_error);
                    stats.out_of_range += usize::from(!check.in_range);
                }
                Err(_) => stats.out_of_range += 1,
            }
        }
    }
    stats
}
