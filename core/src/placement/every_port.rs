//! `every-port` (beyond the reference; the default method): a setup is usable only when every port
//! is reached, so this method maximizes, lexicographically, **the worst port's IK-verified reach**,
//! then the mean reach over the ports, on the optimization sample (independent of the evaluation
//! set). Per assignment of ports to arms:
//!
//! 1. **Table heights**: each height is scored by a coarse scan of the map objective over every
//!    base cell ([`super::exact::coarse_scan`]) with the worst arm weighted
//!    ([`EveryPortOptions::worst_weight`]); the worst humanoid's best decides, and the best
//!    [`EveryPortOptions::table_heights`] heights are searched.
//! 2. **Shortlist** per humanoid and height: the exact objective's coarse-to-fine search
//!    ([`super::exact::search`]) with the same worst-arm weight, keeping
//!    [`EveryPortOptions::candidates`] distinct bases, each with its best mount per arm.
//! 3. **IK in the loop**: every shortlisted base is re-ranked by IK-verified reach of its ports on
//!    the first [`EveryPortOptions::ik_targets`] optimization targets; the maps over-predict at the
//!    workspace edge, and this is where the choice corrects for it.
//! 4. **Joint choice**: the combination of the humanoids' candidates (shared table height, bodies
//!    `robot_spacing` apart, no arm or tool overlap between robots) with the best (worst, mean).
//! 5. **Polish**: compass moves of each humanoid's base in turn, scored by IK, accepted when the
//!    (worst, mean) of all ports improves and the combination stays clear.
//!
//! **Port assignment.** Where the procedure leaves a port's humanoid or arm open (`humanoid: any`,
//! `arm: any`), every assignment of the open ports to free arms is planned with a cheaper search
//! and the best is planned again in full; the chosen assignment is each humanoid's `ports`.
//!
//! **Cancel** ([`PlanOptions::cancel`]): the loops stop at the next table height, candidate, polish
//! move or assignment, and the best plan so far is returned (infeasible when there is none).

use super::evaluate::{EvalOptions, Evaluator, IkEvaluator};
use super::exact::{coarse_scan, search, wrap, Candidate, Feasible, HumanoidObjective};
use super::exact_planner::{candidate_base, combo_clear};
use super::method::{Method, Placement, PlanOptions, Problem, Status};
use super::mount::MountOptions;
use super::setup::{
    index_tuples, infeasible, objective_on, placed_candidate, setups, trace, Setup,
};
use super::targets::{PortTargets, TaskTargets};
use super::PlacementError;
use crate::robot::Side;
use crate::task::procedure::Assignment;
use serde::{Deserialize, Serialize};
use std::time::Instant;

mod warm;
pub use warm::{WarmHumanoid, WarmStart, WARM_SLACK};

/// Settings of the every-port search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EveryPortOptions {
    /// Optimization targets per port verified by IK when ranking bases.
    pub ik_targets: usize,
    /// IK starts per target when ranking (seeded and random).
    pub ik_attempts: usize,
    /// Shortlisted bases per humanoid and table height.
    pub candidates: usize,
    /// Table heights searched (the best by the coarse scan).
    pub table_heights: usize,
    /// Weight of the worst arm's map coverage in the shortlist's objective (the sum of both arms'
    /// coverage counts once).
    pub worst_weight: f64,
    /// Rounds of IK-scored compass moves after the joint choice (each at half the step before).
    pub polish_rounds: usize,
    /// The tool-mount set S_ori of this method. Wider than the reference's (which the other
    /// methods keep in `mounts`): a holder may turn the shaft up to a right angle from E's x axis,
    /// never back along the forearm; a shaft through the robot's own body is refused at evaluation.
    pub mounts: MountOptions,
    /// Optimization targets per port in the map objective of the shortlist search (a prefix of the
    /// optimization sample; IK re-ranks after).
    pub map_targets: usize,
    /// Smallest pattern-search steps of the map search (m, deg): the IK-scored polish refines after.
    pub min_step: f64,
    pub min_yaw_step_deg: f64,
}

impl Default for EveryPortOptions {
    fn default() -> Self {
        EveryPortOptions {
            ik_targets: 48,
            ik_attempts: 24,
            candidates: 4,
            table_heights: 3,
            worst_weight: 10.0,
            polish_rounds: 2,
            mounts: MountOptions {
                range_deg: 90.0,
                step_deg: 30.0,
                rolls_deg: vec![0.0],
            },
            map_targets: 300,
            min_step: 0.01,
            min_yaw_step_deg: 1.0,
        }
    }
}

/// A base of one humanoid with the IK-verified reach of its arms' ports (None: no port).
#[derive(Debug, Clone, Copy)]
struct Scored {
    cand: Candidate,
    reach: [Option<f64>; 2],
}

/// Planar base poses (x, y, ψ).
type Starts = Vec<(f64, f64, f64)>;

/// (worst, mean) of a set of port reaches; empty sets score (0, 0).
fn key(reaches: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut worst, mut sum, mut n) = (f64::INFINITY, 0.0, 0usize);
    for r in reaches {
        worst = worst.min(r);
        sum += r;
        n += 1;
    }
    if n == 0 {
        (0.0, 0.0)
    } else {
        (worst, sum / n as f64)
    }
}

/// Lexicographically better by more than rounding.
fn better(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0 > b.0 + 1e-9 || ((a.0 - b.0).abs() <= 1e-9 && a.1 > b.1 + 1e-9)
}

fn combo_key(combo: &[Scored]) -> (f64, f64) {
    key(combo.iter().flat_map(|s| s.reach.iter().flatten().copied()))
}

/// What the search needs of one humanoid.
struct Humanoid<'a> {
    setup: &'a Setup<'a>,
    /// The worst-weighted map objective on all optimization targets, and on the coarse subsample.
    objective: HumanoidObjective<'a>,
    coarse: HumanoidObjective<'a>,
    /// The ports' first `ik_targets` optimization targets.
    ik_ports: [Option<PortTargets>; 2],
}

struct Search<'a> {
    procedure: &'a crate::task::procedure::Procedure,
    setups: &'a [Setup<'a>],
    humanoids: Vec<Humanoid<'a>>,
    eval: IkEvaluator<super::evaluate::LmIk>,
    targets: &'a TaskTargets,
    opts: &'a PlanOptions,
    spacing: f64,
}

impl<'a> Search<'a> {
    /// The search over `setups` (one per humanoid of `problem`).
    fn new(problem: &Problem<'a>, setups: &'a [Setup<'a>], opts: &'a PlanOptions) -> Self {
        let p = problem.procedure;
        let eo = &opts.every_port;
        let coarse_n = opts.exact.coarse_targets.max(1);
        let truncated = |s: &Setup, n: usize| {
            s.ports.map(|port| {
                port.map(|port| PortTargets {
                    targets: port.targets[..n.min(port.targets.len())].to_vec(),
                    ..port.clone()
                })
            })
        };
        let h0 = problem.targets.h0;
        let humanoids: Vec<Humanoid> = setups
            .iter()
            .map(|s| {
                let cp = truncated(s, coarse_n);
                let mp = truncated(s, eo.map_targets.max(1));
                Humanoid {
                    setup: s,
                    objective: objective_on(
                        s,
                        [mp[0].as_ref(), mp[1].as_ref()],
                        h0,
                        eo.worst_weight,
                    ),
                    coarse: objective_on(s, [cp[0].as_ref(), cp[1].as_ref()], h0, eo.worst_weight),
                    ik_ports: truncated(s, eo.ik_targets),
                }
            })
            .collect();
        let eval = IkEvaluator::new(
            EvalOptions {
                samples: eo.ik_targets,
                attempts: eo.ik_attempts,
                cancel: opts.cancel.clone(),
                ..EvalOptions::default()
            },
            0x1c_5eed,
        )
        .with_tools(p.tools.clone());
        Search {
            procedure: p,
            setups,
            humanoids,
            eval,
            targets: problem.targets,
            opts,
            spacing: p.room.robot_spacing,
        }
    }

    /// The placement of a chosen combination at `table_height`.
    fn placement(&self, combo: &[Scored], table_height: f64, t: Instant) -> Placement {
        let h0 = self.targets.h0;
        let humanoids = self
            .setups
            .iter()
            .zip(combo)
            .enumerate()
            .map(|(hi, (s, sc))| {
                let worst = key(sc.reach.iter().flatten().copied()).0;
                placed_candidate(hi, s, &sc.cand, table_height, h0, worst)
            })
            .collect();
        Placement {
            method: Method::EveryPort,
            procedure: self.procedure.name.clone(),
            status: Status::Feasible,
            table_height,
            humanoids,
            robots_clear: Some(true),
            seconds: t.elapsed().as_secs_f64(),
            warm_start: false,
        }
    }
}

impl Search<'_> {
    /// IK-verified reach of both arms' ports at a candidate base with the table at `h`.
    fn score(&self, hi: usize, cand: Candidate, h: f64) -> Scored {
        let hm = &self.humanoids[hi];
        let s = hm.setup;
        let wb = candidate_base(&cand, h).world_from_base();
        let reach = Side::BOTH.map(|side| {
            let port = hm.ik_ports[side.index()].as_ref()?;
            let mount = s.mounts.mounts[cand.mounts[side.index()]];
            let r = self
                .eval
                .evaluate_port(s.model.arm(side), &wb, &mount, port, self.targets, h);
            Some(r.rate)
        });
        Scored { cand, reach }
    }

    /// Feasibility of humanoid `hi` at table height `h` among `others`.
    fn feasible<'b>(
        &'b self,
        hi: usize,
        h: f64,
        others: &'b [(
            &'b crate::task::base_region::BaseRegion,
            crate::task::base_region::BasePose,
        )],
    ) -> Feasible<'b> {
        Feasible {
            region: &self.humanoids[hi].setup.region,
            table_height: h,
            others,
            spacing: self.spacing,
        }
    }

    /// The coarse scan at table-height index `i`: the worst humanoid's best score, and each
    /// humanoid's best starts (the shortlist's seeds at that height).
    fn height_scan(&self, i: usize) -> (f64, Vec<Starts>) {
        let mut worst = f64::INFINITY;
        let mut starts = Vec::new();
        for hm in &self.humanoids {
            let g = &hm.setup.grid;
            let h = g.table_heights[i];
            let r = g.standing_z - g.crouches[0] - h;
            let cells = g.standing_cells(i);
            let best = coarse_scan(&hm.coarse, &cells, r, self.opts.exact.shortlist);
            let score = best
                .first()
                .map_or(0.0, |&(x, y, yaw)| hm.coarse.evaluate(x, y, yaw, r).score);
            worst = worst.min(score);
            starts.push(best);
        }
        (worst, starts)
    }

    /// Shortlisted bases of humanoid `hi` at table height `h` from the coarse scan's `starts`,
    /// IK-scored, best first.
    fn shortlist(&self, hi: usize, h: f64, starts: &[(f64, f64, f64)]) -> Vec<Scored> {
        if self.opts.cancel.is_set() {
            return Vec::new();
        }
        let hm = &self.humanoids[hi];
        let g = &hm.setup.grid;
        let eo = &self.opts.exact;
        let r = g.standing_z - g.crouches[0] - h;
        let feas = self.feasible(hi, h, &[]);
        let step = self.opts.grid.step;
        let yaw_step = self.opts.grid.yaw_step_deg.to_radians();
        let ep = &self.opts.every_port;
        let search_opts = super::exact::ExactOptions {
            keep: ep.candidates,
            min_step: ep.min_step.max(eo.min_step),
            min_yaw_step_deg: ep.min_yaw_step_deg.max(eo.min_yaw_step_deg),
            ..eo.clone()
        };
        let ts = Instant::now();
        let (found, _) = search(
            &hm.objective,
            &feas,
            starts,
            r,
            step,
            yaw_step,
            &search_opts,
        );
        trace(&format!("  map search humanoid {hi}"), &ts);
        let mut scored: Vec<Scored> = found.into_iter().map(|c| self.score(hi, c, h)).collect();
        scored.sort_by(|a, b| {
            let (ka, kb) = (
                key(a.reach.iter().flatten().copied()),
                key(b.reach.iter().flatten().copied()),
            );
            kb.0.total_cmp(&ka.0).then(kb.1.total_cmp(&ka.1))
        });
        scored
    }

    /// The best clear combination of the humanoids' shortlists at table height `h`.
    fn best_combo(&self, per: &[Vec<Scored>], h: f64) -> Option<Vec<Scored>> {
        let mut combos = index_tuples(per.iter().map(Vec::len));
        let pick = |idx: &[usize]| -> Vec<Scored> {
            idx.iter().enumerate().map(|(hi, &k)| per[hi][k]).collect()
        };
        combos.sort_by(|a, b| {
            let (ka, kb) = (combo_key(&pick(a)), combo_key(&pick(b)));
            kb.0.total_cmp(&ka.0)
                .then(kb.1.total_cmp(&ka.1))
                .then(a.cmp(b))
        });
        combos
            .into_iter()
            .map(|idx| pick(&idx))
            .find(|combo| self.clear(combo, h))
    }

    /// `best` replaced by the best clear combination of `per` at table height `h` when that is
    /// better.
    fn keep_best(&self, best: &mut Option<(f64, Vec<Scored>)>, per: &[Vec<Scored>], h: f64) {
        if let Some(combo) = self.best_combo(per, h) {
            if best
                .as_ref()
                .is_none_or(|b| better(combo_key(&combo), combo_key(&b.1)))
            {
                *best = Some((h, combo));
            }
        }
    }

    /// Bodies spaced and arms apart.
    fn clear(&self, combo: &[Scored], h: f64) -> bool {
        let n = combo.len();
        let spaced = (0..n).all(|a| {
            (a + 1..n).all(|b| {
                self.humanoids[a].setup.region.clear_of(
                    &candidate_base(&combo[a].cand, h),
                    &self.humanoids[b].setup.region,
                    &candidate_base(&combo[b].cand, h),
                    self.spacing,
                )
            })
        });
        let cands: Vec<Candidate> = combo.iter().map(|s| s.cand).collect();
        spaced && combo_clear(self.setups, &cands, self.targets.h0, h, &self.opts.exact)
    }

    /// IK-scored compass moves of each humanoid in turn.
    fn polish(&self, combo: &mut [Scored], h: f64) {
        let (mut d, mut dy) = (
            self.opts.grid.step / 2.0,
            self.opts.grid.yaw_step_deg.to_radians() / 2.0,
        );
        for _ in 0..self.opts.every_port.polish_rounds {
            for hi in 0..combo.len() {
                if self.opts.cancel.is_set() {
                    return;
                }
                let others: Vec<_> = (0..combo.len())
                    .filter(|&j| j != hi)
                    .map(|j| {
                        (
                            &self.humanoids[j].setup.region,
                            candidate_base(&combo[j].cand, h),
                        )
                    })
                    .collect();
                let feas = self.feasible(hi, h, &others);
                let c = combo[hi].cand;
                for (dx, ddy, dyaw) in [
                    (d, 0.0, 0.0),
                    (-d, 0.0, 0.0),
                    (0.0, d, 0.0),
                    (0.0, -d, 0.0),
                    (0.0, 0.0, dy),
                    (0.0, 0.0, -dy),
                ] {
                    let (x, y, yaw) = (c.x + dx, c.y + ddy, wrap(c.yaw + dyaw));
                    if !feas.ok(x, y, yaw, c.r) {
                        continue;
                    }
                    let moved =
                        self.score(hi, self.humanoids[hi].objective.evaluate(x, y, yaw, c.r), h);
                    let mut trial = combo.to_vec();
                    trial[hi] = moved;
                    if better(combo_key(&trial), combo_key(combo)) && self.clear(&trial, h) {
                        combo[hi] = moved;
                    }
                }
            }
            d /= 2.0;
            dy /= 2.0;
        }
    }
}

/// The table-height indices to search, best first, with each humanoid's coarse-scan starts there.
fn ranked_heights(search: &Search, n: usize) -> Vec<(usize, Vec<Starts>)> {
    let heights = search.humanoids[0].setup.grid.table_heights.len();
    let mut scored: Vec<(f64, usize, Vec<Starts>)> = (0..heights)
        .map(|i| {
            if search.opts.cancel.is_set() {
                return (0.0, i, Vec::new());
            }
            let (score, starts) = search.height_scan(i);
            (score, i, starts)
        })
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    scored
        .into_iter()
        .filter(|s| s.0 > 0.0)
        .take(n.max(1))
        .map(|s| (s.1, s.2))
        .collect()
}

/// A plan and its (worst, mean) optimization-sample reach.
type Scoring = (Placement, (f64, f64));

/// Assignments the every-port method plans in full after screening them all.
const FULL_ASSIGNMENTS: usize = 3;

/// The every-port method on the procedure's assignment.
pub(crate) fn plan_assigned(
    problem: &Problem,
    opts: &PlanOptions,
    t: Instant,
) -> Result<Placement, PlacementError> {
    plan_assigned_scored(problem, opts, t).map(|(p, _)| p)
}

/// [`plan_assigned`] with the (worst, mean) optimization-sample reach of its result.
fn plan_assigned_scored(
    problem: &Problem,
    opts: &PlanOptions,
    t: Instant,
) -> Result<Scoring, PlacementError> {
    let p = problem.procedure;
    let setups = setups(problem, opts)?;
    trace("every-port setups", &t);
    let eo = &opts.every_port;
    let search = Search::new(problem, &setups, opts);
    let mut best: Option<(f64, Vec<Scored>)> = None;
    let ts = Instant::now();
    let heights = ranked_heights(&search, eo.table_heights);
    trace("every-port height scan", &ts);
    for (i, starts) in heights {
        if opts.cancel.is_set() {
            break;
        }
        let h = setups[0].grid.table_heights[i];
        let ts = Instant::now();
        let per: Vec<Vec<Scored>> = (0..setups.len())
            .map(|hi| search.shortlist(hi, h, &starts[hi]))
            .collect();
        trace(&format!("every-port shortlists at {h:.2} m"), &ts);
        if per.iter().any(std::vec::Vec::is_empty) {
            continue;
        }
        search.keep_best(&mut best, &per, h);
    }
    let Some((table_height, mut combo)) = best else {
        let reason = "no table height has a base for every humanoid that keeps the spacing and the arms apart";
        return Ok((
            infeasible(Method::EveryPort, p, reason.into(), t),
            (0.0, 0.0),
        ));
    };
    let ts = Instant::now();
    if !opts.cancel.is_set() {
        search.polish(&mut combo, table_height);
    }
    trace("every-port polish", &ts);
    let score = combo_key(&combo);
    let placement = search.placement(&combo, table_height, t);
    Ok((placement, score))
}

/// The every-port method: over the assignments the procedure leaves open, the best by
/// (worst, mean) optimization-sample reach (see the module docs).
pub(crate) fn plan_every_port(
    problem: &Problem,
    opts: &PlanOptions,
    t: Instant,
) -> Result<Placement, PlacementError> {
    let p = problem.procedure;
    let same_robot = problem
        .robots
        .windows(2)
        .all(|w| w[0].name() == w[1].name());
    let assignments = p.assignments(problem.robots.len(), same_robot)?;
    if let Some(w) = &opts.warm_start {
        let names: Vec<&str> = problem.robots.iter().map(|r| r.name()).collect();
        if let Some(a) = w.assignment(&names, &assignments) {
            let procedure = p.with_assignment(&a)?;
            let targets = problem.targets.reassigned(&a);
            let sub = Problem::new(&procedure, problem.robots.clone(), &targets)?;
            if let Some(out) = warm::plan_warm(&sub, opts, w, t)? {
                return Ok(out);
            }
        }
        trace("warm start did not fit or fell short: planning cold", &t);
    }
    if let [only] = assignments.as_slice() {
        // One way to fill the open slots (or none open): plan it, with the ports on their arms.
        let procedure = p.with_assignment(only)?;
        let targets = problem.targets.reassigned(only);
        let sub = Problem::new(&procedure, problem.robots.clone(), &targets)?;
        return plan_assigned(&sub, opts, t);
    }
    let cheap = PlanOptions {
        every_port: EveryPortOptions {
            table_heights: 1,
            candidates: 2,
            polish_rounds: 0,
            ..opts.every_port.clone()
        },
        ..opts.clone()
    };
    // Screen every assignment cheaply, then plan the best few in full.
    let plan_one = |a: &Assignment, o: &PlanOptions| -> Result<Option<Scoring>, PlacementError> {
        let procedure = p.with_assignment(a)?;
        let targets = problem.targets.reassigned(a);
        let sub = Problem::new(&procedure, problem.robots.clone(), &targets)?;
        let (placement, k) = plan_assigned_scored(&sub, o, t)?;
        Ok(placement.feasible().then_some((placement, k)))
    };
    let mut screened: Vec<((f64, f64), usize)> = Vec::new();
    // A cancel keeps the best plan so far, screened or full.
    let mut best: Option<Scoring> = None;
    for (k, a) in assignments.iter().enumerate() {
        if opts.cancel.is_set() {
            break;
        }
        let screen = match plan_one(a, &cheap) {
            Err(PlacementError::Canceled) => break,
            r => r?,
        };
        if let Some((placement, key)) = screen {
            screened.push((key, k));
            if best.as_ref().is_none_or(|b| better(key, b.1)) {
                best = Some((placement, key));
            }
        }
    }
    screened.sort_by(|a, b| {
        b.0 .0
            .total_cmp(&a.0 .0)
            .then(b.0 .1.total_cmp(&a.0 .1))
            .then(a.1.cmp(&b.1))
    });
    let mut full: Option<Scoring> = None;
    for &(_, k) in screened.iter().take(FULL_ASSIGNMENTS) {
        if opts.cancel.is_set() {
            break;
        }
        let planned = match plan_one(&assignments[k], opts) {
            Err(PlacementError::Canceled) => break,
            r => r?,
        };
        if let Some((placement, key)) = planned {
            if full.as_ref().is_none_or(|b| better(key, b.1)) {
                full = Some((placement, key));
            }
        }
    }
    // Canceled: the best full plan, else the best screened one.
    let chosen = if opts.cancel.is_set() {
        full.or(best)
    } else {
        full
    };
    let Some((mut out, _)) = chosen else {
        return Ok(infeasible(
            Method::EveryPort,
            p,
            format!(
                "none of the {} port assignments has a feasible placement",
                assignments.len()
            ),
            t,
        ));
    };
    for h in &mut out.humanoids {
        h.note = Some(format!(
            "port assignment chosen by the planner among {} (ports on this humanoid's arms: {})",
            assignments.len(),
            h.ports
                .iter()
                .map(|(id, side)| format!("{id} {side}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(out)
}
