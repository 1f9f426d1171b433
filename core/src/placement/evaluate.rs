//! IK-verified reach (reference Sec. IV-C): the reach rate of a port is the fraction of its sampled
//! tool-tip targets for which IK finds at least one self-collision-free arm configuration at the
//! chosen base and mount, over any of the target's RCM-compliant tool-base candidates.
//!
//! Per target: each candidate's end-effector pose ᴮT_E = (ᵂT_B)⁻¹ · ᵂT_t0 · (ᴱT_t0)⁻¹ is looked up in
//! the capability map, and IK gets a budget of `attempts` starts for the target:
//! 1. candidates in reachable bins, most configurations first: the bin's representative
//!    configuration and the voxel's other representatives as seeds (up to `max_seeds`);
//! 2. the rest of the budget as random starts, one per candidate in turn (map-reachable candidates
//!    first, then the others), until the budget is spent;
//!
//! candidates farther from the shoulder than the arm's reach bound are never reachable and skipped;
//! and a target none of whose candidates lies in a mapped voxel gets the random starts only when
//! position-only IK reaches one of its positions (`position_screen`; see `evaluate/screen.rs`).
//! 3. a second pass over the targets that failed, seeded with the solutions the first pass found
//!    for other targets of the port in the same map bin, then the same voxel (up to
//!    `neighbour_seeds` per candidate, `neighbour_attempts` starts per target) — neighbours'
//!    solutions are much better seeds than a coarse map's representatives.
//!
//! 4. with `continuous_roll` (default on) and the ports' tools given ([`IkEvaluator::with_tools`]):
//!    a last pass over the targets still failed, in which the tool's free roll about the shaft is a
//!    continuous unknown ([`roll`]): LM over the arm joints and φ on each branch of the RCM closed
//!    form, φ kept in the feasible interval (wrist limits, insertion) of its seed — the sampled rolls,
//!    and the middle of every interval holding none —, `roll_attempts` starts per target (the map's
//!    representative and the bank's solutions at the seed's bin first, then random arms).
//!
//! Reached targets cost a few LM iterations; failures cost the budget, whose starts stop early when
//! LM stalls. Converged means position error ≤ `position_tolerance` and orientation error ≤
//! `angle_tolerance_deg` (defaults 1 mm, 1°). Targets run on rayon's threads; every random draw
//! derives from the seed and the target index, so the result is deterministic. Passes 1–3 do not
//! depend on `continuous_roll`, so the reach with it contains the reach without it.
//!
//! The map also gives the **predicted** reach: the fraction of targets with a candidate in a
//! reachable bin; with the continuous roll, also the targets some feasible roll of which puts E in a
//! reachable bin (every roll bin the feasible φ cross, [`roll::predicted_free_roll`]).
//!
//! | item | what |
//! |---|---|
//! | [`EvalOptions`] | budgets, tolerances, `continuous_roll` |
//! | [`IkSolver`], [`LmIk`] | the IK seam and its LM implementation with the self-collision filter |
//! | [`IkEvaluator`] | the evaluator of these docs ([`Evaluator`]), tools for the continuous roll |
//! | [`roll`] | the continuous free roll: families in the arm's frame, the solve, the prediction |
//! | [`fresh_reach`] | an independent, map-free check of a reach rate (discrete candidates) |

use super::method::Placement;
use super::mount::Mount;
use super::targets::{PortTargets, TaskTargets};
use super::{ArmModel, RobotModel};
use crate::cancel::Cancel;
use crate::kinematics::{fk_all, ArmScratch, Frame};
use crate::robot::Side;
use crate::task::stance::StanceScene;
use crate::task::tool::Tool;
use nalgebra::{Isometry3, Translation3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

mod bank;
pub mod roll;
mod screen;
mod solver;
use bank::{Hit, SeedBank};
use roll::{predicted_free_roll, Known};
pub use solver::{IkSolver, LmIk, SolverScratch};

/// Budgets and tolerances of the evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalOptions {
    /// Tool-tip targets per port (reference: N = 10⁴).
    pub samples: usize,
    /// IK position tolerance (m).
    pub position_tolerance: f64,
    /// IK orientation tolerance (deg).
    pub angle_tolerance_deg: f64,
    /// LM iterations per start.
    pub max_iterations: usize,
    /// Map seeds per map-reachable candidate (the bin's representative first).
    pub max_seeds: usize,
    /// IK starts per target in all (seeded and random).
    pub attempts: usize,
    /// Second pass: seeds per candidate from other targets' solutions in the same bin / voxel.
    pub neighbour_seeds: usize,
    /// Second pass: starts per failed target.
    pub neighbour_attempts: usize,
    /// Number of neighbour passes (each banks the solutions of the previous ones).
    pub neighbour_passes: usize,
    /// Solve the tool's free roll as a continuous variable (targets the discrete candidates miss get
    /// a last pass; the prediction walks every roll bin): needs the tools ([`IkEvaluator::with_tools`]).
    pub continuous_roll: bool,
    /// Continuous-roll pass: starts per target still failed.
    pub roll_attempts: usize,
    /// From the first converged but self-colliding solution of a solve that found no free one,
    /// steps along the arm's self-motion (a redundant arm's null direction; ±1, ±2, … × 0.25 rad),
    /// each re-converged by LM and checked again (0: none).
    pub self_motion_steps: usize,
    /// Position screen: position-only IK starts per candidate position of a target none of whose
    /// candidates lies in a mapped voxel; when none reaches, the target's random starts are
    /// skipped (0: no screen).
    pub position_screen: usize,
    /// Radius of the tool shafts (m): a tool-base candidate whose shaft passes through the robot's
    /// own body (arms excluded) is not reachable. Needs the tools ([`IkEvaluator::with_tools`]).
    pub shaft_radius: f64,
    /// Capsule radius of the arm's links against the table and the patient (m): the clearance
    /// figure ([`PortReach::reached_clear`]), with [`IkEvaluator::with_scene`].
    pub arm_radius: f64,
    /// Set by the caller to stop early: every target not yet solved counts as unreached (the
    /// caller discards the result); not part of the YAML.
    #[serde(skip)]
    pub cancel: Cancel,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            samples: 10_000,
            position_tolerance: 1e-3,
            angle_tolerance_deg: 1.0,
            max_iterations: 60,
            max_seeds: 3,
            attempts: 96,
            neighbour_seeds: 2,
            neighbour_attempts: 12,
            neighbour_passes: 2,
            continuous_roll: true,
            roll_attempts: 8,
            position_screen: 4,
            self_motion_steps: 8,
            shaft_radius: 0.005,
            arm_radius: 0.045,
            cancel: Cancel::default(),
        }
    }
}

/// Reach of one port at one placement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PortReach {
    pub port: usize,
    pub humanoid: usize,
    pub arm: Side,
    pub samples: usize,
    /// Targets with an IK solution.
    pub reached: usize,
    /// reached / samples.
    pub rate: f64,
    /// Fraction of targets with a candidate in a reachable map bin.
    pub predicted: f64,
    /// IK starts spent.
    pub ik_attempts: u64,
    pub seconds: f64,
    /// Targets reached by a solution whose arm (capsules of `arm_radius` through the joint origins)
    /// and tool shaft (tool base to RCM) clear the table and the patient: None without a scene.
    /// The reference does not count these contacts (`reached`); this counts the solution found,
    /// so it is a lower bound of the targets some clear solution reaches.
    pub reached_clear: Option<usize>,
    pub rate_clear: Option<f64>,
    /// Indices (into the port's targets) of the targets not reached, in order.
    #[serde(skip)]
    pub unreached: Vec<u32>,
}

/// Evaluates the reach of a port at a placement (REACH-style seam).
pub trait Evaluator: Sync {
    fn evaluate_port(
        &self,
        arm: &ArmModel,
        world_from_base: &Isometry3<f64>,
        mount: &Mount,
        port: &PortTargets,
        targets: &TaskTargets,
        table_height: f64,
    ) -> PortReach;
}

/// Reach of every port of `targets` at `placement`, in port order (none when the placement is
/// infeasible): each port's arm at its humanoid's base and mount. `each` sees the reaches so far
/// after every port (progress; an `Err` stops the walk and is returned).
pub fn evaluate_placement<E>(
    ev: &impl Evaluator,
    placement: &Placement,
    models: &[&RobotModel],
    targets: &TaskTargets,
    mut each: impl FnMut(&[PortReach]) -> Result<(), E>,
) -> Result<Vec<PortReach>, E> {
    let mut out = Vec::new();
    if !placement.feasible() {
        return Ok(out);
    }
    let mut ports: Vec<&PortTargets> = targets.ports.iter().collect();
    ports.sort_by_key(|p| p.port);
    for port in ports {
        // The arm the placement gives the port (the planner may choose it), else the procedure's.
        let (hi, side) = placement
            .humanoids
            .iter()
            .find_map(|h| {
                h.ports
                    .iter()
                    .find(|(id, _)| *id == port.port)
                    .map(|&(_, side)| (h.humanoid, side))
            })
            .unwrap_or((port.humanoid, port.arm));
        let h = &placement.humanoids[hi];
        let mut reach = ev.evaluate_port(
            models[hi].arm(side),
            &h.base.world_from_base(),
            &h.mounts[side.index()],
            port,
            targets,
            placement.table_height,
        );
        (reach.humanoid, reach.arm) = (hi, side);
        out.push(reach);
        each(&out)?;
    }
    Ok(out)
}

/// The evaluator of the module docs.
pub struct IkEvaluator<S: IkSolver> {
    pub solver: S,
    pub opts: EvalOptions,
    pub seed: u64,
    /// Tools by the ports' tool keys ([`PortTargets::tool`], the procedure's `tools`): the free roll
    /// of a port whose tool is missing here is not solved continuously.
    pub tools: BTreeMap<String, Tool>,
    /// The table and patient solids for the clearance figure (None: not computed).
    pub scene: Option<Arc<StanceScene>>,
}

impl IkEvaluator<LmIk> {
    /// No tools: the discrete candidates only until [`IkEvaluator::with_tools`].
    pub fn new(opts: EvalOptions, seed: u64) -> Self {
        IkEvaluator {
            solver: LmIk::from_eval(&opts),
            opts,
            seed,
            tools: BTreeMap::new(),
            scene: None,
        }
    }
}

impl<S: IkSolver> IkEvaluator<S> {
    /// The tools of the ports (e.g. `procedure.tools.clone()`), for the continuous roll.
    pub fn with_tools(mut self, tools: BTreeMap<String, Tool>) -> Self {
        self.tools = tools;
        self
    }

    /// The procedure's table and patient, for [`PortReach::reached_clear`].
    pub fn with_scene(mut self, scene: StanceScene) -> Self {
        self.scene = Some(Arc::new(scene));
        self
    }

    /// Whether the arm at `q` and the shaft from its tool base to `rcm` (both in W) clear the scene
    /// with the table at `table_height`.
    #[allow(clippy::too_many_arguments)]
    fn clear_of_scene(
        &self,
        scene: &StanceScene,
        arm: &ArmModel,
        world_from_base: &Isometry3<f64>,
        ee_from_t0: &Isometry3<f64>,
        rcm: &Vector3<f64>,
        table_height: f64,
        q: &[f64],
    ) -> bool {
        let caps = super::exact::arm_capsules(arm, world_from_base, q, self.opts.arm_radius);
        let mut fk = ArmScratch::new(&arm.chain);
        let world_from_t0 = world_from_base * fk_all(&arm.chain, &mut fk, q).to_iso() * ee_from_t0;
        let t0 = world_from_t0.translation.vector;
        caps.iter().all(|c| {
            scene
                .capsule_contact(&c.a, &c.b, c.radius, table_height)
                .is_none()
        }) && scene
            .capsule_contact(&t0, rcm, self.opts.shaft_radius, table_height)
            .is_none()
    }
}

/// Per-target random stream.
pub fn target_seed(seed: u64, port: usize, index: usize) -> u64 {
    super::targets::port_seed(
        seed ^ (index as u64).wrapping_mul(0xd6e8_feb8_6659_fd93),
        port,
    )
}

/// One candidate of a target, as seen by the map.
struct Cand {
    pose: Isometry3<f64>,
    count: u8,
    compact: Option<usize>,
    bin: Option<crate::capmap::Bin>,
}

/// Map view of every candidate of a target: ᴮT_E and its lookup; None when beyond the reach bound.
fn candidates(
    arm: &ArmModel,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
    shift: f64,
    world_from_t0: &[Isometry3<f64>],
) -> Vec<Cand> {
    let shoulder = arm.chain.shoulder();
    let reach = arm.reach_bound() + 1e-3;
    world_from_t0
        .iter()
        .filter_map(|t0| {
            let mut w = *t0;
            w.translation.vector.z += shift;
            let pose = base_from_world * w * t0_from_ee;
            if (pose.translation.vector - shoulder).norm() > reach {
                return None;
            }
            let l = arm.lookup(&Frame::from_iso(&pose));
            Some(Cand {
                pose,
                count: l.count,
                compact: l.compact,
                bin: l.bin,
            })
        })
        .collect()
}

/// Whether any candidate of the map predicts the target reachable.
pub fn predicted_reachable(
    arm: &ArmModel,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
    shift: f64,
    world_from_t0: &[Isometry3<f64>],
) -> bool {
    candidates(arm, base_from_world, t0_from_ee, shift, world_from_t0)
        .iter()
        .any(|c| c.count > 0)
}

impl<S: IkSolver> IkEvaluator<S> {
    /// IK for one target: (Some(q) when reached, map-predicted reachable, starts spent).
    #[allow(clippy::too_many_arguments)]
    pub fn solve_target(
        &self,
        arm: &ArmModel,
        base_from_world: &Isometry3<f64>,
        t0_from_ee: &Isometry3<f64>,
        shift: f64,
        world_from_t0: &[Isometry3<f64>],
        seed: u64,
        scratch: &mut SolverScratch,
    ) -> (Option<Vec<f64>>, bool, u64) {
        let o = &self.opts;
        let mut cands = candidates(arm, base_from_world, t0_from_ee, shift, world_from_t0);
        let predicted = cands.iter().any(|c| c.count > 0);
        // Best map reachability first (stable: candidate order breaks ties).
        cands.sort_by_key(|c| (std::cmp::Reverse(c.count), c.compact.is_none()));
        let budget = o.attempts as u64;
        let mut spent = 0u64;
        // 1. Map seeds of the map-reachable candidates (several), then of the candidates whose bin
        //    is unreachable in a voxel with reachable bins (the voxel's representative for the
        //    candidate's approach, one each).
        for pass in 0..2 {
            for (ci, c) in cands.iter().enumerate() {
                if spent >= budget {
                    break;
                }
                let reachable = c.count > 0;
                if reachable != (pass == 0) {
                    continue;
                }
                let mut seeds: Vec<Vec<f64>> = Vec::new();
                if let Some(q) = c.bin.and_then(|b| arm.representative(b)) {
                    seeds.push(q);
                }
                if reachable {
                    if let Some(cv) = c.compact {
                        for q in arm.voxel_representatives(cv) {
                            if seeds.len() >= o.max_seeds {
                                break;
                            }
                            if !seeds.contains(&q) {
                                seeds.push(q);
                            }
                        }
                    }
                }
                seeds.truncate(o.max_seeds.max(1).min((budget - spent) as usize));
                if seeds.is_empty() {
                    continue;
                }
                spent += seeds.len() as u64;
                let s = seed ^ (ci as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                if let Some(q) = self
                    .solver
                    .solve(arm, &c.pose, &seeds, seeds.len(), s, scratch)
                {
                    return (Some(q), predicted, spent);
                }
            }
        }
        // The position screen: out of the arm's reach, no random starts. Its starts do not count
        // against the budget, so a target it lets through gets the same starts as without it.
        let mut screened = 0u64;
        if o.position_screen > 0 && !cands.is_empty() && cands.iter().all(|c| c.compact.is_none()) {
            let positions: Vec<Vector3<f64>> =
                cands.iter().map(|c| c.pose.translation.vector).collect();
            let (reachable, used) = self.solver.position_reachable(
                arm,
                &positions,
                o.position_screen,
                seed ^ 0x5c7e_e2ed,
                scratch,
            );
            if !reachable {
                return (None, predicted, spent + used);
            }
            screened = used;
        }
        // 2. Random starts, one per candidate in turn.
        let mut round = 0u64;
        while spent < budget && !cands.is_empty() {
            for (ci, c) in cands.iter().enumerate() {
                if spent >= budget {
                    break;
                }
                spent += 1;
                let s = seed
                    ^ (ci as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
                    ^ (round + 1).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                if let Some(q) = self.solver.solve(arm, &c.pose, &[], 1, s, scratch) {
                    return (Some(q), predicted, spent + screened);
                }
            }
            round += 1;
        }
        (None, predicted, spent + screened)
    }
}

impl<S: IkSolver> IkEvaluator<S> {
    /// The first `n` targets of `port` without the tool-base candidates whose shaft passes through
    /// the robot's own body at `shifted` (ᴮT_W at the table height); None when the port's tool is
    /// not known.
    fn shaft_clear_candidates(
        &self,
        arm: &ArmModel,
        port: &PortTargets,
        n: usize,
        shifted: &Isometry3<f64>,
    ) -> Option<PortTargets> {
        let tool = self.tools.get(&port.tool)?;
        let (length, radius) = (tool.shaft_length, self.opts.shaft_radius);
        let targets = port.targets[..n]
            .par_iter()
            .map(|t| super::targets::Target {
                world_from_tip: t.world_from_tip,
                world_from_t0: t
                    .world_from_t0
                    .iter()
                    .filter(|w| arm.shaft_clear(&(shifted * *w), length, radius))
                    .copied()
                    .collect(),
            })
            .collect();
        Some(PortTargets {
            targets,
            ..port.clone_header()
        })
    }
}

impl<S: IkSolver> Evaluator for IkEvaluator<S> {
    fn evaluate_port(
        &self,
        arm: &ArmModel,
        world_from_base: &Isometry3<f64>,
        mount: &Mount,
        port: &PortTargets,
        targets: &TaskTargets,
        table_height: f64,
    ) -> PortReach {
        let t = Instant::now();
        let base_from_world = world_from_base.inverse();
        let t0_from_ee = mount.t0_from_ee();
        let shift = table_height - targets.h0;
        let shifted = base_from_world * Translation3::new(0.0, 0.0, shift);
        let n = port.targets.len().min(self.opts.samples);
        let clear = self.shaft_clear_candidates(arm, port, n, &shifted);
        let port = clear.as_ref().unwrap_or(port);
        // Pass 1: map seeds and random starts. Keeps which candidate was solved, for the bank.
        let first: Vec<(Hit, bool, u64, Known)> = port.targets[..n]
            .par_iter()
            .enumerate()
            .map_init(
                || SolverScratch::new(arm),
                |scratch, (i, target)| {
                    if self.opts.cancel.is_set() {
                        return (None, false, 0, None);
                    }
                    let (q, predicted, spent) = self.solve_target(
                        arm,
                        &base_from_world,
                        &t0_from_ee,
                        shift,
                        &target.world_from_t0,
                        target_seed(self.seed, port.port, i),
                        scratch,
                    );
                    // The free roll, when the prediction needs it, is kept for the last pass.
                    let mut known = None;
                    let predicted = predicted || {
                        let free = self.free_roll(arm, port, i, &shifted, &t0_from_ee);
                        let p = free
                            .as_ref()
                            .is_some_and(|f| predicted_free_roll(arm, f, &shifted, &t0_from_ee));
                        known = Some(free);
                        p
                    };
                    let hit = q.map(|q| {
                        // The bin and voxel of the candidate this q reaches.
                        let mut fk = crate::kinematics::ArmScratch::new(&arm.chain);
                        let f = fk_all(&arm.chain, &mut fk, &q);
                        let l = arm.lookup(&f);
                        (l.bin, l.compact, q)
                    });
                    (hit, predicted, spent, known)
                },
            )
            .collect();
        let (first, mut known): (Vec<(Hit, bool, u64)>, Vec<Known>) =
            first.into_iter().map(|(h, p, s, k)| ((h, p, s), k)).unzip();
        let mut bank = SeedBank::default();
        for (hit, _, _) in &first {
            if let Some((b, v, q)) = hit {
                bank.add(*b, *v, q);
            }
        }
        // Passes 2..: failed targets, seeded from the bank of every earlier success.
        let mut solved: Vec<bool> = first.iter().map(|r| r.0.is_some()).collect();
        let mut solutions: Vec<Option<Vec<f64>>> = first
            .iter()
            .map(|r| r.0.as_ref().map(|h| h.2.clone()))
            .collect();
        let mut spent: u64 = first.iter().map(|r| r.2).sum();
        for pass in 0..self.opts.neighbour_passes {
            if self.opts.neighbour_attempts == 0 || bank.by_voxel.is_empty() {
                break;
            }
            let more: Vec<(Hit, u64)> = port.targets[..n]
                .par_iter()
                .enumerate()
                .map_init(
                    || SolverScratch::new(arm),
                    |scratch, (i, target)| {
                        if solved[i] || self.opts.cancel.is_set() {
                            return (None, 0);
                        }
                        let seed = target_seed(self.seed, port.port, i) ^ (pass as u64 + 1);
                        self.retry_target(
                            arm,
                            &base_from_world,
                            &t0_from_ee,
                            shift,
                            &target.world_from_t0,
                            &bank,
                            seed,
                            scratch,
                        )
                    },
                )
                .collect();
            let mut new = 0;
            for (i, (hit, s)) in more.into_iter().enumerate() {
                spent += s;
                if let Some((b, v, q)) = hit {
                    solved[i] = true;
                    bank.add(b, v, &q);
                    solutions[i] = Some(q);
                    new += 1;
                }
            }
            if new == 0 {
                break;
            }
        }
        // Last pass: the free roll as a continuous variable.
        spent += self.roll_pass(
            arm,
            port,
            &shifted,
            &t0_from_ee,
            &bank,
            &mut solutions,
            &mut known,
        );
        for (done, q) in solved.iter_mut().zip(&solutions) {
            *done |= q.is_some();
        }
        let reached = solved.iter().filter(|&&x| x).count();
        let reached_clear = self.scene.as_ref().map(|scene| {
            let rcm = port.rcm + Vector3::z() * shift;
            let ee_from_t0 = t0_from_ee.inverse();
            solutions
                .par_iter()
                .flatten()
                .filter(|q| {
                    self.clear_of_scene(
                        scene,
                        arm,
                        world_from_base,
                        &ee_from_t0,
                        &rcm,
                        table_height,
                        q,
                    )
                })
                .count()
        });
        let predicted = first.iter().filter(|r| r.1).count();
        PortReach {
            port: port.port,
            humanoid: port.humanoid,
            arm: port.arm,
            samples: n,
            reached,
            rate: if n > 0 {
                reached as f64 / n as f64
            } else {
                0.0
            },
            predicted: if n > 0 {
                predicted as f64 / n as f64
            } else {
                0.0
            },
            reached_clear,
            rate_clear: reached_clear.map(|c| if n > 0 { c as f64 / n as f64 } else { 0.0 }),
            ik_attempts: spent,
            seconds: t.elapsed().as_secs_f64(),
            unreached: (0..n as u32).filter(|&i| !solved[i as usize]).collect(),
        }
    }
}

/// Independent check of a reach rate: IK from scratch (no map: `attempts` random starts for every
/// tool-base candidate within the reach bound, default tolerances of `opts`) on the first `n`
/// targets of `port`. Slow; for tests and audits.
#[allow(clippy::too_many_arguments)]
pub fn fresh_reach(
    arm: &ArmModel,
    world_from_base: &Isometry3<f64>,
    mount: &Mount,
    port: &PortTargets,
    targets: &TaskTargets,
    table_height: f64,
    n: usize,
    attempts: usize,
    opts: &EvalOptions,
    seed: u64,
) -> f64 {
    let solver = LmIk::from_eval(opts);
    let base_from_world = world_from_base.inverse();
    let t0_from_ee = mount.t0_from_ee();
    let shift = table_height - targets.h0;
    let shoulder = arm.chain.shoulder();
    let reach = arm.reach_bound() + 1e-3;
    let n = n.min(port.targets.len());
    let hits: usize = port.targets[..n]
        .par_iter()
        .enumerate()
        .map_init(
            || SolverScratch::new(arm),
            |scratch, (i, t)| {
                for (ci, t0) in t.world_from_t0.iter().enumerate() {
                    let mut w = *t0;
                    w.translation.vector.z += shift;
                    let pose = base_from_world * w * t0_from_ee;
                    if (pose.translation.vector - shoulder).norm() > reach {
                        continue;
                    }
                    let s = target_seed(seed ^ 0xf2e5, port.port, i) ^ ci as u64;
                    if solver
                        .solve(arm, &pose, &[], attempts, s, scratch)
                        .is_some()
                    {
                        return 1;
                    }
                }
                0
            },
        )
        .sum();
    if n == 0 {
        0.0
    } else {
        hits as f64 / n as f64
    }
}
