//! RCM inversion (reference Sec. III-C): a tool-tip target ᵂT*_tip → the RCM-compliant tool-base poses
//! ᵂT_t0 with joints q_t such that ᵂT*_tip = ᵂT_t0 · ᵗ⁰T_tip(q_t) (eq. tip_consistency),
//! ‖g_rcm‖ = ‖(p_rcm − p_t0) × a‖ ≤ ε_rcm (eq. g_rcm) and s = (p_rcm − p_t0)·a ∈ [s_min, s_max]
//! (eq. rcm_insertion), within the wrist limits — one target's share of the set S*_t0 (eq. G_T0_star).
//!
//! **Passive** tool: ᵂT_t0 = ᵂT*_tip · (ᵗ⁰T_tip)⁻¹ is unique; it is kept if it meets the RCM condition.
//!
//! **Wristed** tool, closed form. The yaw axis lies at `p_y = p_tip − (l_yr + l_rt)·x_tip`. Every solution
//! has its pitch axis `y0` (t0's y axis) normal to the line `d` from the RCM to `p_y`, so `y0` is one
//! free angle φ about `d` — the free roll of the tool base about the shaft (exactly the shaft when
//! `l_py = 0`; within asin(l_py/|p_y − p_rcm|) of it otherwise). For each sampled φ the yaw axis is
//! `z1 = ±(x_tip × y0)/|·|`, the first wrist link `u1 = y0 × z1`, the pitch axis point
//! `p_p = p_y − l_py·u1`, the shaft `a = (p_p − p_rcm)/|·|`, `s = L − |p_p − p_rcm|`, and
//! q_pitch, q_yaw, q_roll follow from the rotations. Both signs are tried; limits and the insertion range
//! filter. φ = 2πk/K, k = 0..K−1, measured from [`super::perpendicular_basis`] of `d`.
//!
//! **The free roll as a continuous variable**: [`RollFamily`] is the closed form at any φ on either
//! branch ([`RollFamily::candidate_at`]; the sampled candidates above are its values at φ = 2πk/K),
//! with its analytic rate dᵂT_t0/dφ ([`RollFamily::rate_at`]) and the intervals of φ where the limits
//! hold ([`RollFamily::intervals`]). A roll-free scope's family is ᵂT_t0(0)·Rx(φ) (one branch, every
//! φ); a scope not declared roll-free has none.
//!
//! | item | what |
//! |---|---|
//! | [`rcm_candidates`] | the sampled candidates of a tip target |
//! | [`RollFamily`] | ᵂT_t0(φ, branch), its rate, its feasible intervals ([`RollInterval`]) |
//! | [`g_rcm`], [`insertion`], [`rcm_compliant`] | the RCM condition of a tool-base pose |
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use trocar::task::{rcm::{rcm_candidates, RcmOptions}, tool::Tool};
//! let tool = Tool::load_named("wristed").unwrap();
//! let rcm = Vector3::new(0.0, 0.0, 0.3);
//! // A tip 20 cm below the RCM pointing straight down: the shaft is vertical, every roll works.
//! let tip = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0));
//! let c = rcm_candidates(&tool, &tip, &rcm, &RcmOptions { roll_samples: 8 });
//! assert_eq!(c.len(), 8);
//! for cand in &c {
//!     let back = cand.world_from_t0 * tool.t0_from_tip(&cand.joints).unwrap();
//!     assert!((back.translation.vector - tip.translation.vector).norm() < 1e-9);
//!     assert!(cand.rcm_error < 1e-9);
//! }
//! // The same poses as a continuous family: every φ of its feasible interval is a candidate.
//! use trocar::task::rcm::RollFamily;
//! let family = RollFamily::new(&tool, &tip, &rcm).unwrap();
//! let phi = 0.123;
//! let interval = family.interval_containing(phi, 0).unwrap();
//! assert!(interval.contains(phi));
//! let cand = family.candidate_at(phi, 0).unwrap();
//! let back = cand.world_from_t0 * tool.t0_from_tip(&cand.joints).unwrap();
//! assert!((back.translation.vector - tip.translation.vector).norm() < 1e-9);
//! // Its rate by φ: a central difference agrees with the analytic one.
//! let (_, rate) = family.rate_at(phi, 0).unwrap();
//! let (a, b) = (family.rate_at(phi + 1e-6, 0).unwrap().0, family.rate_at(phi - 1e-6, 0).unwrap().0);
//! let v = (a.translation.vector - b.translation.vector) / 2e-6;
//! assert!((v - rate.linear).norm() < 1e-6);
//! ```

use super::tool::{Tool, ToolKind, Wrist, WRIST_DOF};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roll::WristedFamily;
use std::f64::consts::TAU;

mod roll;
pub use roll::{PoseRate, RollFamily, RollInterval, SCAN_STEP};

/// How to enumerate the free roll of the wristed tool.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RcmOptions {
    /// Samples of the free roll φ about the shaft (wristed tools; 0 gives no candidate).
    pub roll_samples: usize,
}

impl Default for RcmOptions {
    /// 12 roll samples (the reference's capability maps use 12 roll bins).
    fn default() -> Self {
        RcmOptions { roll_samples: 12 }
    }
}

/// One RCM-compliant tool-base pose for a tip target.
#[derive(Debug, Clone, PartialEq)]
pub struct RcmCandidate {
    pub world_from_t0: Isometry3<f64>,
    /// Tool joints q_t (pitch, yaw, roll for the wristed tool; empty for the endoscope).
    pub joints: Vec<f64>,
    /// s: distance from t0 to the RCM along the shaft.
    pub insertion: f64,
    /// ‖g_rcm‖ (m).
    pub rcm_error: f64,
    /// The roll sample φ (rad) that produced it (wristed tools, roll-free endoscopes).
    pub roll: Option<f64>,
}

/// The tip pose a candidate reproduces: the target itself, or for a roll-free scope the target rolled
/// by the candidate's φ about its viewing (= shaft) axis.
pub(crate) fn candidate_tip(
    tool: &Tool,
    world_from_tip: &Isometry3<f64>,
    cand: &RcmCandidate,
) -> Isometry3<f64> {
    match (&tool.kind, cand.roll) {
        (
            ToolKind::Endoscope {
                roll_free: true, ..
            },
            Some(phi),
        ) => rolled(world_from_tip, phi),
        _ => *world_from_tip,
    }
}

/// A tip pose turned by φ about its own x (viewing) axis.
fn rolled(world_from_tip: &Isometry3<f64>, phi: f64) -> Isometry3<f64> {
    world_from_tip
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
        )
}

/// g_rcm(ᵂT_t0, ᵂp_rcm) = (p_rcm − p_t0) × a, a = ᵂR_t0·e_x (reference eq. g_rcm).
pub fn g_rcm(world_from_t0: &Isometry3<f64>, world_p_rcm: &Vector3<f64>) -> Vector3<f64> {
    let a = world_from_t0.rotation * Vector3::x();
    (world_p_rcm - world_from_t0.translation.vector).cross(&a)
}

/// s = (p_rcm − p_t0)·a: where along the shaft the RCM lies (reference eq. rcm_insertion).
pub fn insertion(world_from_t0: &Isometry3<f64>, world_p_rcm: &Vector3<f64>) -> f64 {
    let a = world_from_t0.rotation * Vector3::x();
    (world_p_rcm - world_from_t0.translation.vector).dot(&a)
}

/// Whether a tool-base pose meets the RCM tolerance and the insertion range; `(s, ‖g_rcm‖)` if so.
pub fn rcm_compliant(
    tool: &Tool,
    world_from_t0: &Isometry3<f64>,
    world_p_rcm: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let err = g_rcm(world_from_t0, world_p_rcm).norm();
    let s = insertion(world_from_t0, world_p_rcm);
    let [s0, s1] = tool.insertion_range;
    (err <= tool.eps_rcm && s >= s0 && s <= s1).then_some((s, err))
}

/// All RCM-compliant tool-base poses for the tip target `world_from_tip` through `world_p_rcm`
/// (both in the same frame, called W here). Empty when the target is out of the tool's reach.
pub fn rcm_candidates(
    tool: &Tool,
    world_from_tip: &Isometry3<f64>,
    world_p_rcm: &Vector3<f64>,
    opts: &RcmOptions,
) -> Vec<RcmCandidate> {
    match &tool.kind {
        ToolKind::Endoscope {
            roll_free: false, ..
        } => passive_candidate(tool, world_from_tip, world_p_rcm)
            .into_iter()
            .collect(),
        // A 0° scope's tip x axis is its shaft: rolling the tip about it gives the other tool-base rolls.
        // φ = 0 is the target's own roll, so 0 roll samples still give that one.
        ToolKind::Endoscope {
            roll_free: true, ..
        } => (0..opts.roll_samples.max(1))
            .filter_map(|k| {
                let phi = TAU * k as f64 / opts.roll_samples.max(1) as f64;
                let mut c = passive_candidate(tool, &rolled(world_from_tip, phi), world_p_rcm)?;
                c.roll = Some(phi);
                Some(c)
            })
            .collect(),
        ToolKind::Wristed(w) => {
            wristed_candidates(tool, w, world_from_tip, world_p_rcm, opts.roll_samples)
        }
    }
}

fn passive_candidate(
    tool: &Tool,
    world_from_tip: &Isometry3<f64>,
    world_p_rcm: &Vector3<f64>,
) -> Option<RcmCandidate> {
    let t0_from_tip = tool.t0_from_tip(&[]).ok()?;
    let world_from_t0 = world_from_tip * t0_from_tip.inverse();
    let (insertion, rcm_error) = rcm_compliant(tool, &world_from_t0, world_p_rcm)?;
    Some(RcmCandidate {
        world_from_t0,
        joints: Vec::new(),
        insertion,
        rcm_error,
        roll: None,
    })
}

/// Below this a direction is degenerate (no unique normalization).
const DEGENERATE: f64 = 1e-9;

fn wristed_candidates(
    tool: &Tool,
    w: &Wrist,
    world_from_tip: &Isometry3<f64>,
    c: &Vector3<f64>,
    roll_samples: usize,
) -> Vec<RcmCandidate> {
    let Some(family) = WristedFamily::new(tool, w, world_from_tip, c) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for k in 0..roll_samples {
        let phi = TAU * k as f64 / roll_samples as f64;
        for branch in 0..2 {
            out.extend(family.candidate_at(phi, branch));
        }
    }
    out
}

/// Each angle moved by a multiple of 2π into its limits (the one closest to 0), or None.
fn into_limits(w: &Wrist, q: [f64; WRIST_DOF]) -> Option<[f64; WRIST_DOF]> {
    let mut out = q;
    for i in 0..WRIST_DOF {
        let (lo, hi) = (w.lower[i], w.upper[i]);
        let k_lo = ((lo - q[i]) / TAU).ceil();
        let k_hi = ((hi - q[i]) / TAU).floor();
        if k_lo > k_hi {
            return None;
        }
        let k = 0.0_f64.clamp(k_lo, k_hi);
        out[i] = q[i] + k * TAU;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wrist(lo: f64, hi: f64) -> Wrist {
        Wrist {
            pitch_to_yaw: 0.01,
            yaw_to_roll: 0.0,
            roll_to_tip: 0.01,
            lower: [lo; 3],
            upper: [hi; 3],
        }
    }

    #[test]
    fn into_limits_wraps_by_whole_turns_only() {
        let w = wrist(-1.0, 1.0);
        assert_eq!(into_limits(&w, [0.5, -0.5, 0.0]), Some([0.5, -0.5, 0.0]));
        let q = into_limits(&w, [0.5 + TAU, 0.0, 0.0]).unwrap();
        assert!((q[0] - 0.5).abs() < 1e-12);
        assert_eq!(into_limits(&w, [2.0, 0.0, 0.0]), None);
        // A wide roll range keeps the representative closest to zero.
        let wide = wrist(-7.0, 7.0);
        assert!((into_limits(&wide, [0.0, 0.0, 3.0]).unwrap()[2] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn g_rcm_is_zero_on_the_shaft_line_and_grows_off_it() {
        let t0 = Isometry3::translation(1.0, 2.0, 3.0);
        assert!(g_rcm(&t0, &Vector3::new(1.5, 2.0, 3.0)).norm() < 1e-15);
        assert!((g_rcm(&t0, &Vector3::new(1.5, 2.1, 3.0)).norm() - 0.1).abs() < 1e-12);
        assert!((insertion(&t0, &Vector3::new(1.5, 2.1, 3.0)) - 0.5).abs() < 1e-12);
    }
}
