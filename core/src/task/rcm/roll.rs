//! The free roll as a continuous variable: the one-parameter families ᵂT_t0(φ, branch) of tool-base
//! poses of one tip target, their rate dᵂT_t0/dφ (analytic), and the intervals of φ where the tool's
//! limits hold.
//!
//! | tool | family | branches | feasible φ |
//! |---|---|---|---|
//! | roll-free 0° scope | ᵂT_t0(φ) = ᵂT_t0(0) · Rx(φ), ᵂT_t0(0) = ᵂT*_tip · (ᵗ⁰T_tip)⁻¹ | 1 | every φ, or none (insertion, g_rcm do not depend on φ) |
//! | wristed tool | the closed form of the module [`super`] at φ | 2 (sign of the yaw axis) | where the wrist joints (up to whole turns) and the insertion are within range |
//! | other scopes | none (no free roll) | | |
//!
//! Feasible φ are found by a scan at [`SCAN_STEP`] and bisection of its boundaries; a gap narrower than
//! the scan step inside an interval is not seen, so users check [`RollFamily::candidate_at`] at the φ
//! they keep (it applies the limits exactly).

use super::{g_rcm, insertion, into_limits, RcmCandidate, DEGENERATE};
use crate::task::perpendicular_basis;
use crate::task::tool::{Tool, ToolKind, Wrist};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::TAU;

/// Step of the scan for the boundaries of the feasible φ (rad).
pub const SCAN_STEP: f64 = TAU / 180.0;
/// Bisection steps refining a boundary after the scan.
const BISECTIONS: usize = 24;

/// A closed interval of the roll φ (rad); `FULL` is the whole circle (unbounded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollInterval {
    pub lo: f64,
    pub hi: f64,
}

impl RollInterval {
    /// Every φ.
    pub const FULL: RollInterval = RollInterval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// Whether the interval is the whole circle.
    pub fn is_full(&self) -> bool {
        self.hi - self.lo >= TAU
    }

    pub fn contains(&self, phi: f64) -> bool {
        self.lo <= phi && phi <= self.hi
    }

    /// φ moved into the interval (the nearest end when outside).
    pub fn clamp(&self, phi: f64) -> f64 {
        phi.clamp(self.lo, self.hi)
    }
}

/// How a pose moves with φ: the velocity of its origin and its angular velocity, in the pose's
/// reference frame (W for ᵂT_t0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRate {
    pub linear: Vector3<f64>,
    pub angular: Vector3<f64>,
}

/// The tool-base poses ᵂT_t0(φ, branch) of one tip target through one RCM, for a tool with a free roll.
#[derive(Debug, Clone, PartialEq)]
pub struct RollFamily {
    kind: Kind,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Scope {
        world_from_t0: Isometry3<f64>,
        ranges: Ranges,
        rcm: Vector3<f64>,
    },
    Wristed(WristedFamily),
}

impl RollFamily {
    /// The family of `tool` for the tip target `world_from_tip` through `world_p_rcm`; None when the
    /// tool has no free roll (a scope not declared `roll_free`), the target is degenerate, or (scope)
    /// no roll meets the RCM tolerance and insertion range.
    pub fn new(
        tool: &Tool,
        world_from_tip: &Isometry3<f64>,
        world_p_rcm: &Vector3<f64>,
    ) -> Option<RollFamily> {
        let kind = match &tool.kind {
            ToolKind::Endoscope {
                roll_free: false, ..
            } => return None,
            ToolKind::Endoscope {
                roll_free: true, ..
            } => {
                let world_from_t0 = world_from_tip * tool.t0_from_tip(&[]).ok()?.inverse();
                let ranges = Ranges::of(tool);
                ranges.compliant(&world_from_t0, world_p_rcm)?;
                Kind::Scope {
                    world_from_t0,
                    ranges,
                    rcm: *world_p_rcm,
                }
            }
            ToolKind::Wristed(w) => {
                Kind::Wristed(WristedFamily::new(tool, w, world_from_tip, world_p_rcm)?)
            }
        };
        Some(RollFamily { kind })
    }

    /// Number of branches (1 for the scope, 2 for the wristed tool).
    pub fn branches(&self) -> usize {
        match self.kind {
            Kind::Scope { .. } => 1,
            Kind::Wristed(_) => 2,
        }
    }

    /// The candidate at roll φ on `branch`, None where the tool's limits or the insertion range fail
    /// (or the closed form is degenerate). `roll` is `Some(φ)`.
    pub fn candidate_at(&self, phi: f64, branch: usize) -> Option<RcmCandidate> {
        match &self.kind {
            Kind::Scope {
                world_from_t0,
                ranges,
                rcm,
            } => {
                let world_from_t0 = world_from_t0 * rx(phi);
                let (insertion, rcm_error) = ranges.compliant(&world_from_t0, rcm)?;
                Some(RcmCandidate {
                    world_from_t0,
                    joints: Vec::new(),
                    insertion,
                    rcm_error,
                    roll: Some(phi),
                })
            }
            Kind::Wristed(f) => f.candidate_at(phi, branch),
        }
    }

    /// ᵂT_t0 of [`Self::candidate_at`] alone (no allocation).
    pub(crate) fn pose_at(&self, phi: f64, branch: usize) -> Option<Isometry3<f64>> {
        match &self.kind {
            Kind::Scope { .. } => self.candidate_at(phi, branch).map(|c| c.world_from_t0),
            Kind::Wristed(f) => f.pose_at(phi, branch),
        }
    }

    /// Whether φ on `branch` gives a candidate.
    pub fn feasible(&self, phi: f64, branch: usize) -> bool {
        match &self.kind {
            // Rolling about the shaft changes neither the insertion nor g_rcm.
            Kind::Scope { .. } => true,
            Kind::Wristed(f) => f.feasible(phi, branch),
        }
    }

    /// ᵂT_t0(φ, branch) and its rate with φ, limits not applied (None only where degenerate).
    pub fn rate_at(&self, phi: f64, branch: usize) -> Option<(Isometry3<f64>, PoseRate)> {
        match &self.kind {
            Kind::Scope { world_from_t0, .. } => {
                // t0 lies on the shaft, which is the rotation axis: only the orientation moves.
                let t = world_from_t0 * rx(phi);
                let angular = t.rotation * Vector3::x();
                let linear = Vector3::zeros();
                Some((t, PoseRate { linear, angular }))
            }
            Kind::Wristed(f) => f.rate_at(phi, branch),
        }
    }

    /// The feasible interval around φ on `branch` (None when φ is not feasible): scanned outwards at
    /// [`SCAN_STEP`], boundaries bisected; both ends are feasible. `FULL` when no boundary is met.
    pub fn interval_containing(&self, phi: f64, branch: usize) -> Option<RollInterval> {
        if !self.feasible(phi, branch) {
            return None;
        }
        match (
            self.boundary(phi, -1.0, branch),
            self.boundary(phi, 1.0, branch),
        ) {
            (Some(lo), Some(hi)) => Some(RollInterval { lo, hi }),
            _ => Some(RollInterval::FULL),
        }
    }

    /// Every feasible interval of `branch` over one turn, in increasing order of their start (the
    /// starts within [0, 2π); an interval may extend past 2π).
    pub fn intervals(&self, branch: usize) -> Vec<RollInterval> {
        let k_max = (TAU / SCAN_STEP).round() as usize;
        let at = |k: usize| (k % k_max) as f64 * SCAN_STEP;
        let Some(k0) = (0..k_max).find(|&k| !self.feasible(at(k), branch)) else {
            return vec![RollInterval::FULL];
        };
        let mut out = Vec::new();
        let mut prev = false;
        let mut covered = f64::NEG_INFINITY;
        for k in k0 + 1..=k0 + k_max {
            let phi = at(k);
            let now = self.feasible(phi, branch);
            if now && !prev && phi > covered {
                if let Some(i) = self.interval_containing(phi, branch) {
                    covered = i.hi;
                    out.push(i);
                }
            }
            prev = now;
        }
        out.sort_by(|a, b| a.lo.rem_euclid(TAU).total_cmp(&b.lo.rem_euclid(TAU)));
        out
    }

    /// Last feasible φ from the feasible `phi` in direction `dir` (None: a whole turn is feasible).
    fn boundary(&self, phi: f64, dir: f64, branch: usize) -> Option<f64> {
        let steps = (TAU / SCAN_STEP).round() as usize;
        let mut inside = phi;
        let mut outside = None;
        for k in 1..=steps {
            let next = phi + dir * SCAN_STEP * k as f64;
            if !self.feasible(next, branch) {
                outside = Some(next);
                break;
            }
            inside = next;
        }
        let mut outside = outside?;
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (inside + outside);
            if self.feasible(mid, branch) {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        Some(inside)
    }
}

/// The tool's numbers the RCM condition needs (no name: no allocation per family).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ranges {
    shaft_length: f64,
    insertion_range: [f64; 2],
    eps_rcm: f64,
}

impl Ranges {
    fn of(tool: &Tool) -> Ranges {
        Ranges {
            shaft_length: tool.shaft_length,
            insertion_range: tool.insertion_range,
            eps_rcm: tool.eps_rcm,
        }
    }

    /// [`super::rcm_compliant`] with these ranges.
    fn compliant(&self, world_from_t0: &Isometry3<f64>, rcm: &Vector3<f64>) -> Option<(f64, f64)> {
        let err = g_rcm(world_from_t0, rcm).norm();
        let s = insertion(world_from_t0, rcm);
        let [s0, s1] = self.insertion_range;
        (err <= self.eps_rcm && s >= s0 && s <= s1).then_some((s, err))
    }
}

fn rx(phi: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
    )
}

/// The wristed closed form's φ-independent part for one tip target.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct WristedFamily {
    ranges: Ranges,
    wrist: Wrist,
    r_tip: Rotation3<f64>,
    x_tip: Vector3<f64>,
    p_yaw: Vector3<f64>,
    rcm: Vector3<f64>,
    m1: Vector3<f64>,
    m2: Vector3<f64>,
}

/// The closed form at one φ and sign, before the wrist joints.
struct Geometry {
    y0: Vector3<f64>,
    dy0: Vector3<f64>,
    n: Vector3<f64>,
    z1: Vector3<f64>,
    u1: Vector3<f64>,
    p_pitch: Vector3<f64>,
    depth: f64,
    a: Vector3<f64>,
    y_raw: Vector3<f64>,
    r0: Rotation3<f64>,
}

impl WristedFamily {
    pub(super) fn new(
        tool: &Tool,
        w: &Wrist,
        world_from_tip: &Isometry3<f64>,
        c: &Vector3<f64>,
    ) -> Option<WristedFamily> {
        let r_tip = world_from_tip.rotation.to_rotation_matrix();
        let x_tip = r_tip * Vector3::x();
        let p_yaw = world_from_tip.translation.vector - x_tip * w.yaw_to_tip();
        let to_yaw = p_yaw - c;
        let dist = to_yaw.norm();
        if dist < DEGENERATE {
            return None;
        }
        let (m1, m2) = perpendicular_basis(&(to_yaw / dist));
        Some(WristedFamily {
            ranges: Ranges::of(tool),
            wrist: *w,
            r_tip,
            x_tip,
            p_yaw,
            rcm: *c,
            m1,
            m2,
        })
    }

    fn geometry(&self, phi: f64, branch: usize) -> Option<Geometry> {
        let (s, c) = phi.sin_cos();
        let y0 = self.m1 * c + self.m2 * s;
        let n = self.x_tip.cross(&y0);
        if n.norm() < DEGENERATE {
            return None;
        }
        let sign = if branch == 0 { 1.0 } else { -1.0 };
        let z1 = n.normalize() * sign;
        let u1 = y0.cross(&z1);
        let p_pitch = self.p_yaw - u1 * self.wrist.pitch_to_yaw;
        let e = p_pitch - self.rcm;
        let depth = e.norm();
        if depth < DEGENERATE {
            return None;
        }
        let a = e / depth;
        let y_raw = y0 - a * a.dot(&y0);
        let y = y_raw.normalize();
        let r0 = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[a, y, a.cross(&y)]));
        Some(Geometry {
            y0,
            dy0: self.m2 * c - self.m1 * s,
            n,
            z1,
            u1,
            p_pitch,
            depth,
            a,
            y_raw,
            r0,
        })
    }

    /// The candidate of the closed form at φ with the yaw-axis sign of `branch` (0: +, 1: −).
    pub(super) fn candidate_at(&self, phi: f64, branch: usize) -> Option<RcmCandidate> {
        let g = self.geometry(phi, branch)?;
        let q = self.joints(&g)?;
        let world_from_t0 = self.pose(&g);
        let (insertion, rcm_error) = self.ranges.compliant(&world_from_t0, &self.rcm)?;
        Some(RcmCandidate {
            world_from_t0,
            joints: q.to_vec(),
            insertion,
            rcm_error,
            roll: Some(phi),
        })
    }

    /// The wrist joints of the closed form, moved by whole turns into the limits (None if impossible).
    fn joints(&self, g: &Geometry) -> Option<[f64; 3]> {
        let r0 = g.r0;
        let u_t0 = r0.inverse() * g.u1;
        let q_pitch = (-u_t0.z).atan2(u_t0.x);
        let r1 = r0 * Rotation3::from_axis_angle(&Vector3::y_axis(), q_pitch);
        let v = r1.inverse() * self.x_tip;
        let q_yaw = v.y.atan2(v.x);
        let rest =
            (r1 * Rotation3::from_axis_angle(&Vector3::z_axis(), q_yaw)).inverse() * self.r_tip;
        let q_roll = rest[(2, 1)].atan2(rest[(1, 1)]);
        into_limits(&self.wrist, [q_pitch, q_yaw, q_roll])
    }

    /// [`Self::candidate_at`] is Some, without building it (no allocation): the wrist joints within
    /// the limits and the insertion s = L − |p_pitch − p_rcm| in range (t0 lies on the line through
    /// the RCM along the shaft, so g_rcm vanishes up to rounding).
    pub(super) fn feasible(&self, phi: f64, branch: usize) -> bool {
        self.feasible_geometry(phi, branch).is_some()
    }

    fn feasible_geometry(&self, phi: f64, branch: usize) -> Option<Geometry> {
        let g = self.geometry(phi, branch)?;
        let s = self.ranges.shaft_length - g.depth;
        let [s0, s1] = self.ranges.insertion_range;
        (s >= s0 && s <= s1 && self.joints(&g).is_some()).then_some(g)
    }

    /// ᵂT_t0 where [`Self::feasible`].
    fn pose_at(&self, phi: f64, branch: usize) -> Option<Isometry3<f64>> {
        Some(self.pose(&self.feasible_geometry(phi, branch)?))
    }

    /// ᵂT_t0 of the closed form: t0 on the shaft, L before the pitch axis.
    fn pose(&self, g: &Geometry) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(g.p_pitch - g.a * self.ranges.shaft_length),
            UnitQuaternion::from_rotation_matrix(&g.r0),
        )
    }

    /// ᵂT_t0 and its derivative by φ, by the chain rule through the closed form.
    fn rate_at(&self, phi: f64, branch: usize) -> Option<(Isometry3<f64>, PoseRate)> {
        let g = self.geometry(phi, branch)?;
        let unit_rate = |v: &Vector3<f64>, dv: &Vector3<f64>| {
            // d(v/|v|) = (dv − v̂ (v̂·dv)) / |v|
            let n = v.norm();
            let h = v / n;
            (dv - h * h.dot(dv)) / n
        };
        let dn = self.x_tip.cross(&g.dy0);
        let sign = if branch == 0 { 1.0 } else { -1.0 };
        let dz1 = unit_rate(&g.n, &dn) * sign;
        let du1 = g.dy0.cross(&g.z1) + g.y0.cross(&dz1);
        let dp_pitch = -du1 * self.wrist.pitch_to_yaw;
        let da = (dp_pitch - g.a * g.a.dot(&dp_pitch)) / g.depth;
        let dy_raw = g.dy0 - da * g.a.dot(&g.y0) - g.a * (da.dot(&g.y0) + g.a.dot(&g.dy0));
        let dy = unit_rate(&g.y_raw, &dy_raw);
        let y = g.y_raw.normalize();
        let z = g.a.cross(&y);
        let dz = da.cross(&y) + g.a.cross(&dy);
        // ω from the rates of an orthonormal frame's columns: ω = ½ Σ cᵢ × ċᵢ.
        let angular = 0.5 * (g.a.cross(&da) + y.cross(&dy) + z.cross(&dz));
        let linear = dp_pitch - da * self.ranges.shaft_length;
        Some((self.pose(&g), PoseRate { linear, angular }))
    }
}
