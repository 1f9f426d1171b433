//! The reference's *Optimize Base* and *Optimize Base+Mount*: the score matrices H per humanoid
//! ([`super::vote`]), decoded jointly over the table heights with the robot spacing ([`super::decode::choose`]).

use super::decode::choose;
use super::method::{HumanoidPlacement, Placement, PlanOptions, Problem, Status};
use super::setup::{cells, coverage, decoded, infeasible, port_list, trace, Setup};
use super::PlacementError;
use std::time::Instant;

pub(crate) fn plan_votes(
    problem: &Problem,
    setups: &[Setup],
    opts: &PlanOptions,
    t: Instant,
) -> Result<Placement, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    let best = decoded(setups, h0, opts);
    trace("votes", &t);
    let hc = cells(setups, &best);
    let heights = &setups[0].grid.table_heights;
    let Some(choice) = choose(&hc, heights, p.room.robot_spacing, opts.pair_top_k) else {
        return Ok(infeasible(
            opts.method,
            p,
            "no base bin of some humanoid received a vote (targets out of reach from S_B), or no arrangement keeps the robot spacing".into(),
            t,
        ));
    };
    let humanoids = setups
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let m = choice.cells[i];
            let cb = best[i][m];
            let mounts = [
                s.mounts.mounts[cb.n_l as usize],
                s.mounts.mounts[cb.n_r as usize],
            ];
            let base = choice.bases[i];
            HumanoidPlacement {
                humanoid: i,
                robot: s.model.name().to_string(),
                base,
                mounts,
                ports: port_list(s),
                score: Some(cb.score as f64),
                map_coverage: coverage(s, h0, &base, choice.table_height, &mounts),
                note: None,
            }
        })
        .collect();
    Ok(Placement {
        method: opts.method,
        procedure: p.name.clone(),
        status: Status::Feasible,
        table_height: choice.table_height,
        humanoids,
        robots_clear: None,
        seconds: t.elapsed().as_secs_f64(),
        warm_start: false,
    })
}
