//! The continuous free roll in the evaluation: a tip target is reached when some roll φ of the tool
//! base about the shaft (on some branch of the RCM closed form), with the tool's joints it implies
//! within their limits and the insertion within range, has a self-collision-free arm IK solution.
//!
//! | item | what |
//! |---|---|
//! | [`FreeRoll`] | a target's [`RollFamily`] with its feasible φ intervals per branch and the φ seeds |
//! | [`ArmRollFamily`] | ᴮT_E(φ) = ᴮT_W · ᵂT_t0(φ, branch) · ᵗ⁰T_E with its rate: the family the LM solves |
//! | [`solve_free_roll`] | LM over (q, φ) from map, bank and random starts, each φ kept in its seed's interval |
//! | [`predicted_free_roll`] | the map's prediction over every roll bin the feasible φ cross |
//! | [`may_reach`] | a cheap gate: whether E comes within the reach bound at any roll |

use super::{target_seed, IkEvaluator, IkSolver, LmIk, SeedBank, SolverScratch};
use crate::kinematics::ik::family::{ik_family_start, PoseFamily};
use crate::kinematics::{fk_all, Frame, IkOptions};
use crate::placement::targets::PortTargets;
use crate::placement::ArmModel;
use crate::task::rcm::RcmOptions;
use crate::task::rcm::{RcmCandidate, RollFamily, RollInterval};
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use std::f64::consts::TAU;

/// A seed of the roll: φ on a branch, and the feasible interval it stays in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollSeed {
    pub phi: f64,
    pub branch: usize,
    pub interval: RollInterval,
}

/// A target's roll family, its feasible intervals (per branch) and the φ seeds: the `roll_samples`
/// sampled rolls 2πk/K that are feasible, then the middle of every interval holding none of them.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeRoll {
    pub family: RollFamily,
    pub intervals: Vec<Vec<RollInterval>>,
    pub seeds: Vec<RollSeed>,
    /// The tool's shaft (length, radius) that must clear the robot's own body at a solution
    /// ([`ArmModel::shaft_clear`]); None: not checked.
    pub shaft: Option<(f64, f64)>,
}

impl FreeRoll {
    pub fn new(family: RollFamily, roll_samples: usize) -> FreeRoll {
        let intervals: Vec<Vec<RollInterval>> = (0..family.branches())
            .map(|b| family.intervals(b))
            .collect();
        let mut seeds = Vec::new();
        let k_max = roll_samples.max(1);
        for (branch, list) in intervals.iter().enumerate() {
            let mut used = vec![false; list.len()];
            for k in 0..k_max {
                let phi = TAU * k as f64 / k_max as f64;
                let found = list
                    .iter()
                    .position(|i| i.contains(phi) || i.contains(phi + TAU));
                if let Some(j) = found {
                    used[j] = true;
                    seeds.push(RollSeed {
                        phi: if list[j].contains(phi) {
                            phi
                        } else {
                            phi + TAU
                        },
                        branch,
                        interval: list[j],
                    });
                }
            }
            for (j, i) in list.iter().enumerate() {
                if !used[j] && !i.is_full() {
                    let phi = 0.5 * (i.lo + i.hi);
                    seeds.push(RollSeed {
                        phi,
                        branch,
                        interval: *i,
                    });
                }
            }
        }
        FreeRoll {
            family,
            intervals,
            seeds,
            shaft: None,
        }
    }
}

/// ᴮT_E(φ) of one branch: `base_from_world` (with any table shift folded in) · ᵂT_t0(φ) · `t0_from_ee`.
#[derive(Debug, Clone, Copy)]
pub struct ArmRollFamily<'a> {
    pub family: &'a RollFamily,
    pub branch: usize,
    pub base_from_world: Isometry3<f64>,
    pub t0_from_ee: Isometry3<f64>,
}

impl PoseFamily for ArmRollFamily<'_> {
    fn pose_and_rate(&self, phi: f64) -> Option<(Isometry3<f64>, Vector3<f64>, Vector3<f64>)> {
        let (world_from_t0, rate) = self.family.rate_at(phi, self.branch)?;
        let world_from_ee = world_from_t0 * self.t0_from_ee;
        let lever = world_from_ee.translation.vector - world_from_t0.translation.vector;
        let v_world = rate.linear + rate.angular.cross(&lever);
        let r = self.base_from_world.rotation;
        Some((
            self.base_from_world * world_from_ee,
            r * v_world,
            r * rate.angular,
        ))
    }
}

/// A reached target: arm joints, the roll and branch, and the tool candidate there.
#[derive(Debug, Clone, PartialEq)]
pub struct RollSolution {
    pub q: Vec<f64>,
    pub phi: f64,
    pub branch: usize,
    pub candidate: RcmCandidate,
}

/// Where the search starts: arm seeds per φ seed (e.g. map representatives), then random arms.
pub struct RollStarts<'a> {
    /// For each of `FreeRoll::seeds`, arm configurations to start from.
    pub arm_seeds: &'a [Vec<Vec<f64>>],
    /// Starts in all (seeded first, then random arms cycling over the φ seeds).
    pub attempts: usize,
    pub seed: u64,
}

/// Arm IK over the free roll (module docs): the first start that converges to a self-collision-free
/// q at a φ whose candidate exists. Deterministic for `starts.seed`.
pub fn solve_free_roll(
    arm: &ArmModel,
    free: &FreeRoll,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
    starts: &RollStarts,
    opts: &IkOptions,
    scratch: &mut SolverScratch,
) -> (Option<RollSolution>, u64) {
    let chain = &arm.chain;
    let mut spent = 0u64;
    if free.seeds.is_empty() {
        return (None, spent);
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(starts.seed);
    let mut q0 = vec![0.0; chain.dof()];
    let seeded = free.seeds.iter().enumerate().flat_map(|(i, s)| {
        starts
            .arm_seeds
            .get(i)
            .into_iter()
            .flatten()
            .map(move |q| (s, Some(q)))
    });
    let random = (0..).map(|k| (&free.seeds[k % free.seeds.len()], None));
    for (s, q) in seeded.chain(random) {
        if spent >= starts.attempts as u64 {
            break;
        }
        spent += 1;
        match q {
            Some(q) => q0.copy_from_slice(q),
            None => {
                for (i, v) in q0.iter_mut().enumerate() {
                    *v = rng.random_range(chain.lower[i]..=chain.upper[i]);
                }
            }
        }
        let target = ArmRollFamily {
            family: &free.family,
            branch: s.branch,
            base_from_world: *base_from_world,
            t0_from_ee: *t0_from_ee,
        };
        let range = (s.interval.lo, s.interval.hi);
        let Some(sol) = ik_family_start(chain, &mut scratch.ik, &target, range, &q0, s.phi, opts)
        else {
            continue;
        };
        // The limits exactly at the φ found (the interval may hide a gap narrower than its scan).
        let Some(candidate) = free.family.candidate_at(sol.phi, s.branch) else {
            continue;
        };
        if let Some((length, radius)) = free.shaft {
            let base_from_t0 = base_from_world * candidate.world_from_t0;
            if !arm.shaft_clear(&base_from_t0, length, radius) {
                continue;
            }
        }
        fk_all(chain, &mut scratch.fk, &sol.q);
        if arm.collision.check(&scratch.fk, &mut scratch.cs) {
            continue;
        }
        let solution = RollSolution {
            q: sol.q,
            phi: sol.phi,
            branch: s.branch,
            candidate,
        };
        return (Some(solution), spent);
    }
    (None, spent)
}

/// ᴮT_E of the candidate at φ, or None where the tool's limits fail or E is beyond the arm's reach.
pub fn base_from_ee_at(
    arm: &ArmModel,
    family: &RollFamily,
    phi: f64,
    branch: usize,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
) -> Option<Isometry3<f64>> {
    let pose = base_from_world * family.pose_at(phi, branch)? * t0_from_ee;
    let reach = arm.reach_bound() + 1e-3;
    ((pose.translation.vector - arm.chain.shoulder()).norm() <= reach).then_some(pose)
}

/// Whether E may come within the arm's reach bound at some roll (limits ignored): E at 24 rolls per
/// branch, each with a margin of its speed by φ times the spacing of the rolls. A cheap gate before
/// the feasible intervals are scanned.
pub fn may_reach(
    arm: &ArmModel,
    family: &RollFamily,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
) -> bool {
    const ROLLS: usize = 24;
    let spacing = TAU / ROLLS as f64;
    let reach = arm.reach_bound() + 1e-3;
    let shoulder = arm.chain.shoulder();
    (0..family.branches()).any(|branch| {
        let f = ArmRollFamily {
            family,
            branch,
            base_from_world: *base_from_world,
            t0_from_ee: *t0_from_ee,
        };
        (0..ROLLS).any(|k| {
            f.pose_and_rate(spacing * k as f64)
                .is_some_and(|(pose, v, _)| {
                    (pose.translation.vector - shoulder).norm() <= reach + v.norm() * spacing
                })
        })
    })
}

/// Whether some feasible roll puts E in a reachable map bin with the shaft clear of the body
/// ([`FreeRoll::shaft`]): every feasible interval is walked at a quarter of the map's roll-bin width
/// (and its ends), each φ checked against the tool's limits.
pub fn predicted_free_roll(
    arm: &ArmModel,
    free: &FreeRoll,
    base_from_world: &Isometry3<f64>,
    t0_from_ee: &Isometry3<f64>,
) -> bool {
    let step = TAU / arm.map.grid().params.rolls as f64 / 4.0;
    free.intervals.iter().enumerate().any(|(branch, list)| {
        list.iter().any(|i| {
            let (lo, hi) = if i.is_full() {
                (0.0, TAU)
            } else {
                (i.lo, i.hi)
            };
            let steps = ((hi - lo) / step).ceil().max(1.0) as usize;
            (0..=steps).any(|k| {
                let phi = (lo + step * k as f64).min(hi);
                base_from_ee_at(arm, &free.family, phi, branch, base_from_world, t0_from_ee)
                    .is_some_and(|pose| {
                        arm.lookup(&Frame::from_iso(&pose)).count > 0
                            && free.shaft.is_none_or(|(length, radius)| {
                                let base_from_t0 = pose * t0_from_ee.inverse();
                                arm.shaft_clear(&base_from_t0, length, radius)
                            })
                    })
            })
        })
    })
}

/// A target's free roll once computed (the inner None: it has none, or E stays beyond reach).
pub(super) type Known = Option<Option<FreeRoll>>;

impl<S: IkSolver> IkEvaluator<S> {
    /// The free roll of port `port`'s target `index` when the continuous roll is on, the port's
    /// tool has one and E may come within reach ([`may_reach`]; `shifted` = ᴮT_W at the table
    /// height).
    pub(super) fn free_roll(
        &self,
        arm: &ArmModel,
        port: &PortTargets,
        index: usize,
        shifted: &Isometry3<f64>,
        t0_from_ee: &Isometry3<f64>,
    ) -> Option<FreeRoll> {
        if !self.opts.continuous_roll {
            return None;
        }
        let tool = self.tools.get(&port.tool)?;
        let family = RollFamily::new(tool, &port.targets[index].world_from_tip, &port.rcm)?;
        may_reach(arm, &family, shifted, t0_from_ee).then(|| FreeRoll {
            shaft: Some((tool.shaft_length, self.opts.shaft_radius)),
            ..FreeRoll::new(family, RcmOptions::default().roll_samples)
        })
    }

    /// The continuous-roll pass over the targets without a solution (records the ones it reaches),
    /// with the free rolls `known` from the prediction; starts spent.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn roll_pass(
        &self,
        arm: &ArmModel,
        port: &PortTargets,
        shifted: &Isometry3<f64>,
        t0_from_ee: &Isometry3<f64>,
        bank: &SeedBank,
        solutions: &mut [Option<Vec<f64>>],
        known: &mut [Known],
    ) -> u64 {
        if !self.opts.continuous_roll || self.opts.roll_attempts == 0 {
            return 0;
        }
        let more: Vec<(Option<Vec<f64>>, u64)> = solutions
            .par_iter()
            .zip(known.par_iter_mut())
            .enumerate()
            .map_init(
                || SolverScratch::new(arm),
                |scratch, (i, (sol, known))| {
                    if self.opts.cancel.is_set() {
                        return (None, 0);
                    }
                    let free = sol
                        .is_none()
                        .then(|| {
                            known.take().unwrap_or_else(|| {
                                self.free_roll(arm, port, i, shifted, t0_from_ee)
                            })
                        })
                        .flatten();
                    free.map_or((None, 0), |free| {
                        let seed = target_seed(self.seed, port.port, i) ^ 0x5011;
                        self.roll_target(arm, shifted, t0_from_ee, free, bank, seed, scratch)
                    })
                },
            )
            .collect();
        let mut spent = 0;
        for (i, (hit, s)) in more.into_iter().enumerate() {
            spent += s;
            if hit.is_some() {
                solutions[i] = hit;
            }
        }
        spent
    }

    /// The continuous-roll pass for a failed target: its φ seeds ordered by the map (most
    /// configurations first; seeds beyond the reach bound dropped), each with the bin's
    /// representative and the bank's solutions as arm seeds. (reached, starts spent).
    #[allow(clippy::too_many_arguments)]
    fn roll_target(
        &self,
        arm: &ArmModel,
        shifted: &Isometry3<f64>,
        t0_from_ee: &Isometry3<f64>,
        mut free: FreeRoll,
        bank: &SeedBank,
        seed: u64,
        scratch: &mut SolverScratch,
    ) -> (Option<Vec<f64>>, u64) {
        let o = &self.opts;
        let mut keyed: Vec<(u8, RollSeed, Vec<Vec<f64>>)> = Vec::new();
        for s in &free.seeds {
            let Some(pose) =
                base_from_ee_at(arm, &free.family, s.phi, s.branch, shifted, t0_from_ee)
            else {
                continue;
            };
            let l = arm.lookup(&Frame::from_iso(&pose));
            let mut seeds: Vec<Vec<f64>> = l
                .bin
                .and_then(|b| arm.representative(b))
                .into_iter()
                .collect();
            let from_bin = l.bin.and_then(|b| bank.by_bin.get(&b));
            let from_voxel = l.compact.and_then(|v| bank.by_voxel.get(&v));
            for q in from_bin
                .into_iter()
                .flatten()
                .chain(from_voxel.into_iter().flatten())
            {
                if seeds.len() > o.neighbour_seeds {
                    break;
                }
                if !seeds.contains(q) {
                    seeds.push(q.clone());
                }
            }
            keyed.push((l.count, *s, seeds));
        }
        keyed.sort_by_key(|k| std::cmp::Reverse(k.0));
        free.seeds = keyed.iter().map(|k| k.1).collect();
        let arm_seeds: Vec<Vec<Vec<f64>>> = keyed.into_iter().map(|k| k.2).collect();
        let starts = RollStarts {
            arm_seeds: &arm_seeds,
            attempts: o.roll_attempts,
            seed,
        };
        let ik_opts = LmIk::from_eval(o).opts;
        let (hit, spent) =
            solve_free_roll(arm, &free, shifted, t0_from_ee, &starts, &ik_opts, scratch);
        (hit.map(|h| h.q), spent)
    }
}
