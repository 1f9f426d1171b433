//! Beyond the reference:
//!
//! **(a) The exact objective.** Instead of vote counts, the number of targets whose required
//! end-effector pose ᴮT_E = (ᵂT_B(b))⁻¹ · ᵂT_t0 · (ᴱT_t0,k)⁻¹ falls in a reachable map bin for some
//! tool-base candidate, for the best mount k of each arm, evaluated per base candidate b; a humanoid's
//! score is the sum over its arms of the fraction of the arm's port targets so covered (each port
//! weighs the same, whatever its candidates per target), plus `balance` × the worst arm's fraction
//! (optional, [`ExactOptions::balance`]), plus [`DEPTH_WEIGHT`] × the mean dexterity
//! of the covering voxels (fraction of orientations reachable there): with a few hundred targets the
//! coverage saturates over whole regions, and the dexterity term moves the choice inside them, away
//! from the workspace boundary where the map's bins are least reliable.
//!
//! **(b) Coarse-to-fine search** over (x, y, ψ) at a table height: a shortlist (the best cells of the
//! reference's vote matrices, the best cells of a scan of the exact objective itself over every base
//! cell on a subsample of the targets ([`coarse_scan`]), plus the heuristic's base), a finer local grid
//! around the best of them,
//! then a continuous pattern search (compass moves in x, y, ψ, halving the steps to millimetres and
//! tenths of a degree). The objective is piecewise constant, so only strict improvements move.
//!
//! **(c) Joint placement.** All humanoids share the table height; bodies stay `robot_spacing`
//! apart ([`crate::task::base_region::BaseRegion::clear_of`]) and inside S_B (which keeps them off
//! the table and patient); and no arm or tool of one robot overlaps another robot's at the chosen
//! configuration — each used arm at an IK solution for its port's central target, links as capsules
//! between joint origins (radius `arm_radius`), the tool as a capsule from t0 to the RCM.

use super::evaluate::{IkEvaluator, SolverScratch};
use super::mount::{MountSet, MAX_MOUNTS};
use super::targets::PortTargets;
use super::yaw_bins::YawBinCache;
use super::{rz_t_mul, ArmModel, RobotModel};
use crate::kinematics::{fk_all, ArmScratch};
use crate::robot::Side;
use crate::task::base_region::{BasePose, BaseRegion};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExactOptions {
    /// Shortlisted vote cells per humanoid and table height.
    pub shortlist: usize,
    /// Best shortlisted cells refined on a finer local grid.
    pub fine_starts: usize,
    /// Best local-grid points refined continuously.
    pub refine_starts: usize,
    /// Table heights explored (the best of the vote decode).
    pub table_heights: usize,
    /// Smallest pattern-search steps (m, deg).
    pub min_step: f64,
    pub min_yaw_step_deg: f64,
    /// Capsule radius of arm links for the robot–robot check (m).
    pub arm_radius: f64,
    /// Capsule radius of tool shafts (m).
    pub tool_radius: f64,
    /// Candidate poses kept per humanoid and table height for the joint choice.
    pub keep: usize,
    /// Weight of the worst arm's covered fraction added to the humanoid's summed score: with 1, a
    /// base where both arms reach 60 % beats one where one arm reaches 100 % and the other nothing
    /// (a surgery needs every port). 0 (default): the plain count of covered targets. Measured on
    /// G1 cholecystectomy (report/README.md): 1 gives 66 / 67 / 14 / 40 % IK-verified per port, 0 gives
    /// 99 / 56 / 98 / 0 % — the maps over-predict at the workspace edge where balanced bases sit.
    pub balance: f64,
    /// Targets per port of the coarse scan of the exact objective over all base cells (0: no scan;
    /// the shortlist then comes from the votes alone).
    pub coarse_targets: usize,
}

impl Default for ExactOptions {
    fn default() -> Self {
        ExactOptions {
            shortlist: 24,
            fine_starts: 6,
            refine_starts: 3,
            table_heights: 3,
            min_step: 0.005,
            min_yaw_step_deg: 0.5,
            arm_radius: 0.045,
            tool_radius: 0.005,
            keep: 4,
            coarse_targets: 32,
            balance: 0.0,
        }
    }
}

/// One arm's optimization targets, precomputed for fast evaluation of the exact objective.
pub struct ArmObjective<'a> {
    pub arm: &'a ArmModel,
    pub port: usize,
    n_targets: usize,
    /// Target t's candidates are `offsets[t]..offsets[t + 1]`.
    offsets: Vec<u32>,
    /// ᵂp_E − (0, 0, h0) per (candidate, mount), and ᵂR_E.
    pos: Vec<Vector3<f64>>,
    rot: Vec<Matrix3<f64>>,
    n_m: usize,
    /// Every mount puts E at the same point (t* = 0): one voxel test per candidate.
    shared_position: bool,
    /// Orientation bins of `rot` per base yaw.
    bins: YawBinCache,
}

impl<'a> ArmObjective<'a> {
    pub fn new(arm: &'a ArmModel, port: &PortTargets, mounts: &MountSet, h0: f64) -> Self {
        let n_m = mounts.len();
        assert!(n_m <= MAX_MOUNTS);
        let te: Vec<Isometry3<f64>> = mounts.t0_from_ee();
        let mut offsets = vec![0u32];
        let (mut pos, mut rot) = (Vec::new(), Vec::new());
        for t in &port.targets {
            for c in &t.world_from_t0 {
                for m in &te {
                    let we = c * m;
                    pos.push(we.translation.vector - Vector3::z() * h0);
                    rot.push(*we.rotation.to_rotation_matrix().matrix());
                }
            }
            offsets.push((pos.len() / n_m) as u32);
        }
        let shared_position = mounts
            .mounts
            .iter()
            .all(|m| m.translation.iter().all(|v| v.abs() < 1e-12));
        let pos_len = pos.len();
        ArmObjective {
            arm,
            port: port.port,
            n_targets: port.targets.len(),
            offsets,
            pos,
            rot,
            n_m,
            shared_position,
            bins: YawBinCache::new(pos_len),
        }
    }

    pub fn n_targets(&self) -> usize {
        self.n_targets
    }

    /// Targets covered per mount (mounts outside `allowed` are 0) at base (x, y, ψ) with relative
    /// height r = z_B − h.
    pub fn counts(&self, x: f64, y: f64, yaw: f64, r: f64, allowed: u64) -> Vec<u32> {
        self.coverage(x, y, yaw, r, allowed).0
    }

    /// [`Self::counts`] and, per mount, the summed dexterity of the covering voxels (the fraction of
    /// orientation bins reachable in the voxel where each covered target was first reached): a
    /// measure of how deep inside the workspace the targets fall, used to break ties.
    pub fn coverage(&self, x: f64, y: f64, yaw: f64, r: f64, allowed: u64) -> (Vec<u32>, Vec<f64>) {
        let (s, c) = yaw.sin_cos();
        let mut counts = vec![0u32; self.n_m];
        let mut depth = vec![0.0f64; self.n_m];
        let inv_o = 1.0 / self.arm.map.grid().orientations() as f64;
        let base = Vector3::new(x, y, r);
        let arm = self.arm;
        let bins = self.bins.at(yaw);
        let to_base = |p: &Vector3<f64>| {
            let d = p - base;
            Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
        };
        for t in 0..self.n_targets {
            let mut reached = 0u64;
            for cand in self.offsets[t] as usize..self.offsets[t + 1] as usize {
                let first = cand * self.n_m;
                let mut voxel = if self.shared_position {
                    match arm.compact_voxel(&to_base(&self.pos[first])) {
                        Some(v) => Some(v),
                        None => continue,
                    }
                } else {
                    None
                };
                let mut todo = allowed & !reached;
                while todo != 0 {
                    let k = todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    if !self.shared_position {
                        voxel = arm.compact_voxel(&to_base(&self.pos[first + k]));
                    }
                    let Some(v) = voxel else { continue };
                    let o = bins.get(first + k, || {
                        arm.orientation_bin(&rz_t_mul(s, c, &self.rot[first + k]))
                    });
                    if arm.map.compact_reachable(v, o) {
                        reached |= 1 << k;
                        depth[k] += arm.map.voxel_orientations(v) as f64 * inv_o;
                    }
                }
                if reached == allowed {
                    break;
                }
            }
            let mut bits = reached;
            while bits != 0 {
                counts[bits.trailing_zeros() as usize] += 1;
                bits &= bits - 1;
            }
        }
        (counts, depth)
    }
}

/// Weight of the mean dexterity of the covering voxels against the covered fraction.
pub const DEPTH_WEIGHT: f64 = 0.02;

/// A scored base candidate of one humanoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Relative height z_B − h.
    pub r: f64,
    pub score: f64,
    /// Best mount per arm (left, right).
    pub mounts: [usize; 2],
    /// Covered targets per arm with that mount.
    pub covered: [u32; 2],
}

/// The exact objective of one humanoid (both arms).
pub struct HumanoidObjective<'a> {
    pub arms: [Option<ArmObjective<'a>>; 2],
    /// Mounts that may be chosen (bit k = mount k).
    pub allowed: u64,
    pub default_mount: usize,
    pub region: &'a BaseRegion,
    /// Weight of the worst arm's value added to the sum ([`ExactOptions::balance`]).
    pub balance: f64,
}

impl<'a> HumanoidObjective<'a> {
    /// Score, best mounts and coverage at (x, y, ψ, r).
    pub fn evaluate(&self, x: f64, y: f64, yaw: f64, r: f64) -> Candidate {
        let mut cand = Candidate {
            x,
            y,
            yaw,
            r,
            score: 0.0,
            mounts: [self.default_mount; 2],
            covered: [0; 2],
        };
        let mut worst = f64::INFINITY;
        for (i, a) in self.arms.iter().enumerate() {
            let Some(a) = a else { continue };
            let (counts, depth) = a.coverage(x, y, yaw, r, self.allowed);
            let n = a.n_targets().max(1) as f64;
            // Coverage fraction plus a small dexterity term (ties and near-ties go to the base
            // whose targets sit deeper in the workspace); ties keep the default mount.
            let value = |k: usize| counts[k] as f64 / n + DEPTH_WEIGHT * depth[k] / n;
            let mut best = self.default_mount;
            for k in 0..counts.len() {
                if value(k) > value(best) + 1e-12 {
                    best = k;
                }
            }
            cand.mounts[i] = best;
            cand.covered[i] = counts[best];
            cand.score += value(best);
            worst = worst.min(value(best));
        }
        if worst.is_finite() {
            cand.score += self.balance * worst;
        }
        cand
    }
}

/// Feasibility of a humanoid's base with the table at `table_height`: inside S_B and clear of the
/// other humanoids.
pub struct Feasible<'a> {
    pub region: &'a BaseRegion,
    pub table_height: f64,
    pub others: &'a [(&'a BaseRegion, BasePose)],
    pub spacing: f64,
}

impl Feasible<'_> {
    /// Base (x, y, ψ) at relative height r = z_B − h.
    pub fn ok(&self, x: f64, y: f64, yaw: f64, r: f64) -> bool {
        let me = BasePose {
            x,
            y,
            z: r + self.table_height,
            yaw,
        };
        self.region.admits_at(&me, self.table_height)
            && self
                .others
                .iter()
                .all(|(region, b)| self.region.clear_of(&me, region, b, self.spacing))
    }
}

/// An angle in (−π, π].
pub(crate) fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let x = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if x <= -std::f64::consts::PI {
        x + t
    } else {
        x
    }
}

/// Evaluate the points that are feasible, in parallel; None for infeasible ones.
fn evaluate_all(
    obj: &HumanoidObjective,
    feasible: &Feasible,
    pts: &[(f64, f64, f64)],
    r: f64,
) -> Vec<Option<Candidate>> {
    pts.par_iter()
        .map(|&(x, y, yaw)| {
            feasible
                .ok(x, y, yaw, r)
                .then(|| obj.evaluate(x, y, yaw, r))
        })
        .collect()
}

/// The coarse level of the search: `obj` (usually on a subsample of the targets) at every point of
/// `cells` (admitted by S_B: [`super::base_grid::BaseGrid::standing_cells`]), the `n` best
/// distinct planar positions (at most two yaws each), best first.
pub fn coarse_scan(
    obj: &HumanoidObjective,
    cells: &[(f64, f64, f64)],
    r: f64,
    n: usize,
) -> Vec<(f64, f64, f64)> {
    let mut scored: Vec<Candidate> = cells
        .par_iter()
        .map(|&(x, y, yaw)| obj.evaluate(x, y, yaw, r))
        .filter(|c| c.score > 0.0)
        .collect();
    sort_candidates(&mut scored);
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for c in scored {
        if out.len() >= n {
            break;
        }
        let same = out
            .iter()
            .filter(|o| (o.0 - c.x).abs() < 1e-9 && (o.1 - c.y).abs() < 1e-9)
            .count();
        if same < 2 {
            out.push((c.x, c.y, c.yaw));
        }
    }
    out
}

/// Compass search from `start` with initial steps (m, rad) down to the minimum steps.
pub fn pattern_search(
    obj: &HumanoidObjective,
    feasible: &Feasible,
    start: Candidate,
    step: f64,
    yaw_step: f64,
    opts: &ExactOptions,
) -> (Candidate, usize) {
    let mut cur = start;
    let (mut d, mut dy) = (step, yaw_step);
    let min_yaw = opts.min_yaw_step_deg.to_radians();
    let mut evals = 0;
    while d >= opts.min_step || dy >= min_yaw {
        let dirs = [
            (d, 0.0, 0.0),
            (-d, 0.0, 0.0),
            (0.0, d, 0.0),
            (0.0, -d, 0.0),
            (0.0, 0.0, dy),
            (0.0, 0.0, -dy),
            (d, d, 0.0),
            (-d, -d, 0.0),
            (d, -d, 0.0),
            (-d, d, 0.0),
        ];
        let pts: Vec<(f64, f64, f64)> = dirs
            .iter()
            .map(|(a, b, c)| (cur.x + a, cur.y + b, wrap(cur.yaw + c)))
            .collect();
        let res = evaluate_all(obj, feasible, &pts, cur.r);
        evals += res.iter().filter(|r| r.is_some()).count();
        let best = res
            .into_iter()
            .flatten()
            .fold(None::<Candidate>, |acc, c| match acc {
                Some(a) if a.score >= c.score => Some(a),
                _ => Some(c),
            });
        match best {
            Some(b) if b.score > cur.score + 1e-12 => cur = b,
            _ => {
                d /= 2.0;
                dy /= 2.0;
            }
        }
    }
    (cur, evals)
}

/// The coarse-to-fine search of one humanoid at one relative height: shortlist → local grid →
/// pattern search. Returns up to `opts.keep` distinct candidates, best first, and the evaluations.
pub fn search(
    obj: &HumanoidObjective,
    feasible: &Feasible,
    shortlist: &[(f64, f64, f64)],
    r: f64,
    step: f64,
    yaw_step: f64,
    opts: &ExactOptions,
) -> (Vec<Candidate>, usize) {
    let mut evals = 0;
    let mut scored: Vec<Candidate> = evaluate_all(obj, feasible, shortlist, r)
        .into_iter()
        .flatten()
        .collect();
    evals += scored.len();
    sort_candidates(&mut scored);
    // Finer local grid (half steps) around the best shortlisted cells.
    let mut fine: Vec<(f64, f64, f64)> = Vec::new();
    for c in scored.iter().take(opts.fine_starts) {
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    if i == 0 && j == 0 && k == 0 {
                        continue;
                    }
                    fine.push((
                        c.x + i as f64 * step / 2.0,
                        c.y + j as f64 * step / 2.0,
                        wrap(c.yaw + k as f64 * yaw_step / 2.0),
                    ));
                }
            }
        }
    }
    let more: Vec<Candidate> = evaluate_all(obj, feasible, &fine, r)
        .into_iter()
        .flatten()
        .collect();
    evals += more.len();
    scored.extend(more);
    sort_candidates(&mut scored);
    let starts = distinct(&scored, step, yaw_step, opts.refine_starts);
    let mut out = Vec::new();
    for s in starts {
        let (c, e) = pattern_search(obj, feasible, s, step / 2.0, yaw_step / 2.0, opts);
        evals += e;
        out.push(c);
    }
    out.extend(scored.iter().take(opts.keep).copied());
    sort_candidates(&mut out);
    (distinct(&out, step, yaw_step, opts.keep), evals)
}

/// Best first; ties by position (deterministic).
pub fn sort_candidates(v: &mut [Candidate]) {
    v.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.x.total_cmp(&b.x))
            .then(a.y.total_cmp(&b.y))
            .then(a.yaw.total_cmp(&b.yaw))
    });
}

/// Up to `n` candidates at least a cell or a yaw step apart from each other (in order).
fn distinct(v: &[Candidate], step: f64, yaw_step: f64, n: usize) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    for c in v {
        if out.len() >= n {
            break;
        }
        let far = out.iter().all(|o| {
            (o.x - c.x).hypot(o.y - c.y) >= step * 0.999
                || wrap(o.yaw - c.yaw).abs() >= yaw_step * 0.999
        });
        if far {
            out.push(*c);
        }
    }
    out
}

/// A capsule (segment a–b, radius) in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    pub a: Vector3<f64>,
    pub b: Vector3<f64>,
    pub radius: f64,
}

impl Capsule {
    pub fn overlaps(&self, o: &Capsule) -> bool {
        crate::kinematics::collision::segment_distance(&self.a, &self.b, &o.a, &o.b)
            < self.radius + o.radius
    }
}

/// The arm configuration used for the robot–robot check: [`port_solution`], else the nominal
/// configuration.
pub fn representative_configuration(
    arm: &ArmModel,
    port: &PortTargets,
    world_from_base: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
    shift: f64,
) -> Vec<f64> {
    port_solution(arm, port, world_from_base, t0_from_ee, shift)
        .unwrap_or_else(|| arm.chain.nominal.clone())
}

/// A representative IK solution of `arm` for `port`: the solution for the port target whose tip is
/// nearest the mean tip position (the next nearest when it fails, up to eight; a few attempts
/// each, map seeds), the targets at table height `h0 + shift`. None when none of them is solved.
///
/// The same inputs give the same configuration (fixed seeds); it is what the placement node puts
/// on `/tf_static` for the arm's end effector.
pub fn port_solution(
    arm: &ArmModel,
    port: &PortTargets,
    world_from_base: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
    shift: f64,
) -> Option<Vec<f64>> {
    if port.targets.is_empty() {
        return None;
    }
    let mean: Vector3<f64> = port
        .targets
        .iter()
        .map(|t| t.world_from_tip.translation.vector)
        .sum::<Vector3<f64>>()
        / port.targets.len() as f64;
    let mut order: Vec<usize> = (0..port.targets.len()).collect();
    order.sort_by(|&a, &b| {
        let da = (port.targets[a].world_from_tip.translation.vector - mean).norm();
        let db = (port.targets[b].world_from_tip.translation.vector - mean).norm();
        da.total_cmp(&db).then(a.cmp(&b))
    });
    let eval = IkEvaluator::new(Default::default(), 0x5eed);
    let mut scratch = SolverScratch::new(arm);
    let base_from_world = world_from_base.inverse();
    order.iter().take(8).find_map(|&i| {
        eval.solve_target(
            arm,
            &base_from_world,
            t0_from_ee,
            shift,
            &port.targets[i].world_from_t0,
            i as u64,
            &mut scratch,
        )
        .0
    })
}

/// Capsules of an arm at configuration `q` (links between joint origins, then to E) in the world.
pub fn arm_capsules(
    arm: &ArmModel,
    world_from_base: &Isometry3<f64>,
    q: &[f64],
    radius: f64,
) -> Vec<Capsule> {
    let mut s = ArmScratch::new(&arm.chain);
    let ee = fk_all(&arm.chain, &mut s, q);
    let mut pts: Vec<Vector3<f64>> = s.frames.iter().map(|f| f.p).collect();
    pts.push(ee.p);
    pts.windows(2)
        .filter(|w| (w[1] - w[0]).norm() > 1e-6)
        .map(|w| Capsule {
            a: (world_from_base * Point3::from(w[0])).coords,
            b: (world_from_base * Point3::from(w[1])).coords,
            radius,
        })
        .collect()
}

/// Everything of one humanoid that the robot–robot check needs.
pub struct PlacedHumanoid<'a> {
    pub model: &'a RobotModel,
    pub base: BasePose,
    /// Per side: (port targets, mount transform ᴱT_t0) when the arm holds a port.
    pub arms: [Option<(&'a PortTargets, Isometry3<f64>)>; 2],
}

/// Capsules of a placed humanoid's used arms and tools at their representative configurations.
pub fn humanoid_capsules(
    h: &PlacedHumanoid,
    h0: f64,
    table_height: f64,
    opts: &ExactOptions,
) -> Vec<Capsule> {
    let wb = h.base.world_from_base();
    let mut out = Vec::new();
    for side in Side::BOTH {
        let Some((port, ee_from_t0)) = &h.arms[side.index()] else {
            continue;
        };
        let arm = h.model.arm(side);
        let shift = table_height - h0;
        let q = representative_configuration(arm, port, &wb, &ee_from_t0.inverse(), shift);
        out.extend(arm_capsules(arm, &wb, &q, opts.arm_radius));
        // The tool: from t0 (E · ᴱT_t0) to the RCM.
        let mut s = ArmScratch::new(&arm.chain);
        let ee = fk_all(&arm.chain, &mut s, &q).to_iso();
        let t0 = wb * ee * ee_from_t0;
        let rcm = port.rcm + Vector3::z() * shift;
        out.push(Capsule {
            a: t0.translation.vector,
            b: rcm,
            radius: opts.tool_radius,
        });
    }
    out
}

/// Whether no capsule of one humanoid overlaps a capsule of another.
pub fn robots_clear(caps: &[Vec<Capsule>]) -> bool {
    for i in 0..caps.len() {
        for j in i + 1..caps.len() {
            for a in &caps[i] {
                if caps[j].iter().any(|b| a.overlaps(b)) {
                    return false;
                }
            }
        }
    }
    true
}
