//! The exact method's driver: per table height a coarse-to-fine search of each humanoid
//! ([`super::exact::search`]), the best clear combination, then joint refinement and a finer table height.

use super::decode::{best_cells, choose_at};
use super::exact::{
    coarse_scan, humanoid_capsules, pattern_search, robots_clear, search, Candidate, ExactOptions,
    Feasible, HumanoidObjective,
};
use super::heuristic::plan_heuristic;
use super::method::{Method, Placement, PlanOptions, Problem, Status};
use super::setup::{
    cells, decoded, index_tuples, infeasible, objective, objective_on, placed, placed_candidate,
    setups, Setup,
};
use super::targets::PortTargets;
use super::PlacementError;
use crate::task::base_region::BasePose;
use std::time::Instant;

pub(crate) fn plan_exact(
    problem: &Problem,
    setups: &[Setup],
    opts: &PlanOptions,
    t: Instant,
) -> Result<Placement, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    let eo = &opts.exact;
    let spacing = p.room.robot_spacing;
    let best = decoded(setups, h0, opts);
    let hc = cells(setups, &best);
    let heights = setups[0].grid.table_heights.clone();
    // Table heights to explore: the best of the vote decode (by the pair's summed votes).
    let mut ranked: Vec<(u64, usize)> = (0..heights.len())
        .filter_map(|i| {
            choose_at(&hc, i, heights[i], spacing, opts.pair_top_k).map(|c| (c.score, i))
        })
        .collect();
    ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    if ranked.is_empty() {
        return Ok(infeasible(
            Method::Exact,
            p,
            "no base bin of some humanoid received a vote (targets out of reach from S_B), or no arrangement keeps the robot spacing".into(),
            t,
        ));
    }
    let objs: Vec<HumanoidObjective> = setups
        .iter()
        .map(|s| objective(s, h0, eo.balance))
        .collect();
    // The coarse scan's objective: the same, on the first `coarse_targets` targets of each port.
    let coarse_ports: Vec<[Option<PortTargets>; 2]> = setups
        .iter()
        .map(|s| {
            s.ports.map(|p| {
                p.map(|p| PortTargets {
                    targets: p.targets[..eo.coarse_targets.min(p.targets.len())].to_vec(),
                    ..p.clone()
                })
            })
        })
        .collect();
    let coarse_objs: Vec<HumanoidObjective> = setups
        .iter()
        .zip(&coarse_ports)
        .map(|(s, cp)| objective_on(s, [cp[0].as_ref(), cp[1].as_ref()], h0, eo.balance))
        .collect();
    let step = opts.grid.step;
    let yaw_step = opts.grid.yaw_step_deg.to_radians();
    let heur = plan_heuristic(problem, setups, t)?;
    // Per table height: each humanoid's candidates, then the best clear combination.
    let mut best_total: Option<(f64, usize, Vec<Candidate>)> = None;
    for &(_, i) in ranked.iter().take(eo.table_heights.max(1)) {
        if opts.cancel.is_set() {
            break;
        }
        let h = heights[i];
        let mut per: Vec<Vec<Candidate>> = Vec::new();
        for (hi, s) in setups.iter().enumerate() {
            let r = s.grid.standing_z - s.grid.crouches[0] - h;
            let mut short: Vec<(f64, f64, f64)> = best_cells(&hc[hi], i, eo.shortlist * 4)
                .into_iter()
                .map(|(m, _)| s.grid.planar_pose(s.grid.split(m).0))
                .collect();
            dedup_planar(&mut short, eo.shortlist);
            if let Some(hb) = heur.humanoids.get(hi) {
                short.push((hb.base.x, hb.base.y, hb.base.yaw));
            }
            let feas = Feasible {
                region: &s.region,
                table_height: h,
                others: &[],
                spacing,
            };
            if eo.coarse_targets > 0 {
                let cells = s.grid.standing_cells(i);
                short.extend(coarse_scan(&coarse_objs[hi], &cells, r, eo.shortlist));
            }
            let (c, _) = search(&objs[hi], &feas, &short, r, step, yaw_step, eo);
            per.push(c);
        }
        if per.iter().any(std::vec::Vec::is_empty) {
            continue;
        }
        if let Some((score, combo)) = best_combo(setups, &per, h0, h, spacing, eo) {
            if best_total.as_ref().is_none_or(|b| score > b.0) {
                best_total = Some((score, i, combo));
            }
        }
    }
    let Some((_, i, mut combo)) = best_total else {
        return Ok(infeasible(
            Method::Exact,
            p,
            "no combination of the humanoids' best bases keeps the robot spacing and the arms apart".into(),
            t,
        ));
    };
    let mut table_height = heights[i];
    // Coordinate refinement with the other humanoids fixed, then a finer table height.
    refine_jointly(
        setups,
        &objs,
        &mut combo,
        table_height,
        h0,
        step / 4.0,
        yaw_step / 4.0,
        spacing,
        eo,
    );
    for dh in [opts.grid.height_step / 2.0, opts.grid.height_step / 4.0] {
        for sign in [1.0, -1.0] {
            let h2 = table_height + sign * dh;
            if h2 < p.table.height_range[0] - 1e-9 || h2 > p.table.height_range[1] + 1e-9 {
                continue;
            }
            let mut trial: Vec<Candidate> = combo
                .iter()
                .zip(&objs)
                .map(|(c, o)| o.evaluate(c.x, c.y, c.yaw, c.r + table_height - h2))
                .collect();
            refine_jointly(
                setups,
                &objs,
                &mut trial,
                h2,
                h0,
                step / 4.0,
                yaw_step / 4.0,
                spacing,
                eo,
            );
            let old: f64 = combo.iter().map(|c| c.score).sum();
            let new: f64 = trial.iter().map(|c| c.score).sum();
            let admitted = setups
                .iter()
                .zip(&trial)
                .all(|(s, c)| s.region.admits_at(&candidate_base(c, h2), h2));
            if admitted && new > old + 1e-12 && combo_clear(setups, &trial, h0, h2, eo) {
                combo = trial;
                table_height = h2;
                break;
            }
        }
    }
    let humanoids = setups
        .iter()
        .zip(&combo)
        .enumerate()
        .map(|(hi, (s, c))| placed_candidate(hi, s, c, table_height, h0, c.score))
        .collect();
    Ok(Placement {
        method: Method::Exact,
        procedure: p.name.clone(),
        status: Status::Feasible,
        table_height,
        humanoids,
        robots_clear: Some(true),
        seconds: t.elapsed().as_secs_f64(),
        warm_start: false,
    })
}

/// Keep the first `n` planar poses that are not the same (x, y) with another yaw already kept twice.
fn dedup_planar(v: &mut Vec<(f64, f64, f64)>, n: usize) {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for &c in v.iter() {
        if out.len() >= n {
            break;
        }
        let same = out
            .iter()
            .filter(|o| (o.0 - c.0).abs() < 1e-9 && (o.1 - c.1).abs() < 1e-9)
            .count();
        if same < 2 {
            out.push(c);
        }
    }
    *v = out;
}

pub(crate) fn candidate_base(c: &Candidate, table_height: f64) -> BasePose {
    BasePose {
        x: c.x,
        y: c.y,
        z: c.r + table_height,
        yaw: c.yaw,
    }
}

pub(crate) fn combo_clear(
    setups: &[Setup],
    combo: &[Candidate],
    h0: f64,
    h: f64,
    eo: &ExactOptions,
) -> bool {
    let caps: Vec<_> = setups
        .iter()
        .zip(combo)
        .map(|(s, c)| {
            let mounts = [s.mounts.mounts[c.mounts[0]], s.mounts.mounts[c.mounts[1]]];
            humanoid_capsules(&placed(s, candidate_base(c, h), &mounts), h0, h, eo)
        })
        .collect();
    robots_clear(&caps)
}

/// The best combination (one candidate per humanoid) that keeps the spacing and the arms apart.
fn best_combo(
    setups: &[Setup],
    per: &[Vec<Candidate>],
    h0: f64,
    h: f64,
    spacing: f64,
    eo: &ExactOptions,
) -> Option<(f64, Vec<Candidate>)> {
    // Enumerate index tuples by total score (small lists: at most keep^n).
    let mut combos = index_tuples(per.iter().map(Vec::len));
    let total = |idx: &[usize]| {
        idx.iter()
            .enumerate()
            .map(|(hi, &k)| per[hi][k].score)
            .sum::<f64>()
    };
    combos.sort_by(|a, b| total(b).total_cmp(&total(a)).then(a.cmp(b)));
    for idx in combos {
        let combo: Vec<Candidate> = idx.iter().enumerate().map(|(hi, &k)| per[hi][k]).collect();
        let spaced = (0..combo.len()).all(|a| {
            (a + 1..combo.len()).all(|b| {
                setups[a].region.clear_of(
                    &candidate_base(&combo[a], h),
                    &setups[b].region,
                    &candidate_base(&combo[b], h),
                    spacing,
                )
            })
        });
        if spaced && combo_clear(setups, &combo, h0, h, eo) {
            return Some((total(&idx), combo));
        }
    }
    None
}

/// Pattern search of each humanoid in turn with the others fixed (spacing enforced); a step that
/// breaks the robot–robot check is undone.
#[allow(clippy::too_many_arguments)]
fn refine_jointly(
    setups: &[Setup],
    objs: &[HumanoidObjective],
    combo: &mut [Candidate],
    h: f64,
    h0: f64,
    step: f64,
    yaw_step: f64,
    spacing: f64,
    eo: &ExactOptions,
) {
    for hi in 0..combo.len() {
        let others: Vec<_> = (0..combo.len())
            .filter(|&j| j != hi)
            .map(|j| (&setups[j].region, candidate_base(&combo[j], h)))
            .collect();
        let feas = Feasible {
            region: &setups[hi].region,
            table_height: h,
            others: &others,
            spacing,
        };
        let start = combo[hi];
        let (c, _) = pattern_search(&objs[hi], &feas, start, step, yaw_step, eo);
        if c.score > start.score + 1e-12 {
            combo[hi] = c;
            if !combo_clear(setups, combo, h0, h, eo) {
                combo[hi] = start;
            }
        }
    }
}

/// The exact objective ([`super::exact`]: covered fraction per arm with the best mount, the balance
/// and dexterity terms) of each humanoid at a placement's bases and table height, over `problem`'s
/// targets and `opts`' full mount set. For comparing methods on one objective.
pub fn exact_objective(
    problem: &Problem,
    opts: &PlanOptions,
    placement: &Placement,
) -> Result<Vec<f64>, PlacementError> {
    let o = PlanOptions {
        method: Method::Exact,
        ..opts.clone()
    };
    let setups = setups(problem, &o)?;
    let h0 = problem.targets.h0;
    Ok(setups
        .iter()
        .zip(&placement.humanoids)
        .map(|(s, h)| {
            objective(s, h0, o.exact.balance)
                .evaluate(
                    h.base.x,
                    h.base.y,
                    h.base.yaw,
                    h.base.z - placement.table_height,
                )
                .score
        })
        .collect())
}
