//! What every method starts from: per humanoid its ports, S_B, the base grid and the mount set;
//! and the helpers the methods share (votes, coverage, the robot–robot check of a result).

use super::base_grid::BaseGrid;
use super::decode::{best_per_cell, CellBest, HumanoidCells};
use super::exact::{
    humanoid_capsules, robots_clear, ArmObjective, Candidate, ExactOptions, HumanoidObjective,
    PlacedHumanoid,
};
use super::method::{HumanoidPlacement, Method, Placement, PlanOptions, Problem, Status};
use super::mount::{Mount, MountSet};
use super::targets::PortTargets;
use super::vote::{vote_with, voters, ScoreMatrix, VoteInput};
use super::{PlacementError, RobotModel};
use crate::robot::Side;
use crate::task::base_region::{BasePose, BaseRegion, Rect2, StanceRule};
use crate::task::procedure::Procedure;
use nalgebra::Vector2;
use std::time::Instant;

/// Stage timings on stderr when `TROCAR_TRACE` is set (development aid).
pub(crate) fn trace(what: &str, t: &Instant) {
    if std::env::var_os("TROCAR_TRACE").is_some() {
        eprintln!("[trace] {what}: {:.3} s", t.elapsed().as_secs_f64());
    }
}

/// Per-humanoid setup shared by the methods.
pub(crate) struct Setup<'a> {
    pub(crate) model: &'a RobotModel,
    pub(crate) ports: [Option<&'a PortTargets>; 2],
    pub(crate) region: BaseRegion,
    pub(crate) grid: BaseGrid,
    pub(crate) mounts: MountSet,
}

/// The window of floor where a base can reach any of the humanoid's targets.
pub(crate) fn window(
    model: &RobotModel,
    ports: &[Option<&PortTargets>; 2],
    step: f64,
) -> Option<Rect2> {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for side in Side::BOTH {
        let Some(p) = ports[side.index()] else {
            continue;
        };
        let reach = model.arm(side).horizontal_reach + step;
        for t0 in p.tool_bases() {
            let v = t0.translation.vector.xy();
            lo = lo.inf(&(v - Vector2::repeat(reach)));
            hi = hi.sup(&(v + Vector2::repeat(reach)));
        }
    }
    (lo.x.is_finite() && hi.x > lo.x).then_some(Rect2 { min: lo, max: hi })
}

pub(crate) fn setups<'a>(
    problem: &Problem<'a>,
    opts: &PlanOptions,
) -> Result<Vec<Setup<'a>>, PlacementError> {
    setups_in(problem, opts, None)
}

/// [`setups`] with each humanoid's base grid over `windows[h]` instead of the floor its arms can
/// reach from (a warm start searches near its previous bases); the check that S_B is not empty is
/// then left out.
pub(crate) fn setups_in<'a>(
    problem: &Problem<'a>,
    opts: &PlanOptions,
    windows: Option<&[Rect2]>,
) -> Result<Vec<Setup<'a>>, PlacementError> {
    let p = problem.procedure;
    let mut out = Vec::new();
    for (h, model) in problem.robots.iter().enumerate() {
        if opts.cancel.is_set() {
            return Err(PlacementError::Canceled);
        }
        let cfg = &model.robot.config;
        let region = match opts.stance {
            StanceRule::Body => {
                BaseRegion::for_robot(p, problem.targets.h0, cfg)?.with_body(&model.robot, p)
            }
            StanceRule::Footprint => BaseRegion::for_robot(p, problem.targets.h0, cfg)?,
        };
        let ports = [problem.port(h, Side::Left), problem.port(h, Side::Right)];
        let win = match windows {
            Some(w) => w[h],
            None => {
                not_empty(&region, p, model, opts)?;
                window(model, &ports, opts.grid.step).unwrap_or(region.room)
            }
        };
        let grid = BaseGrid::for_robot(&region, win, p, cfg, &opts.grid)?;
        let t = cfg.tool_mount.translation;
        let mounts = match opts.method {
            Method::Heuristic | Method::Base => MountSet::default_only(t),
            Method::BaseMount | Method::Exact => MountSet::new(&opts.mounts, t)?,
            Method::EveryPort => MountSet::new(&opts.every_port.mounts, t)?,
        };
        out.push(Setup {
            model,
            ports,
            region,
            grid,
            mounts,
        });
    }
    Ok(out)
}

/// S_B itself must not be empty (bad input): some cell of the room admits some yaw.
fn not_empty(
    region: &BaseRegion,
    p: &Procedure,
    model: &RobotModel,
    opts: &PlanOptions,
) -> Result<(), PlacementError> {
    let yaws: Vec<f64> = (0..8)
        .map(|k| k as f64 * std::f64::consts::FRAC_PI_4)
        .collect();
    if !region.grid(opts.grid.step.max(0.05), &yaws)?.is_empty() {
        return Ok(());
    }
    let cfg = &model.robot.config;
    Err(PlacementError::EmptyRegion {
        procedure: p.name.clone(),
        robot: model.name().to_string(),
        reason: format!(
            "no footprint {:.2} × {:.2} m fits in the room x {:?}, y {:?} at {:.2} m from the table",
            cfg.footprint.length, cfg.footprint.width, p.room.x, p.room.y, p.room.table_clearance
        ),
    })
}

/// H^L and H^R of one humanoid (None for an arm without a port).
pub(crate) fn votes(s: &Setup, h0: f64, o: &PlanOptions) -> [Option<ScoreMatrix>; 2] {
    Side::BOTH.map(|side| {
        s.ports[side.index()].map(|port| {
            let few = PortTargets {
                targets: port.targets.iter().take(o.vote_targets).cloned().collect(),
                ..port.clone()
            };
            let (poses, w) = voters(&few, o.weighting, o.vote_candidates);
            let arm = s.model.arm(side);
            let pool = if o.vote_pool > 0 {
                o.vote_pool
            } else {
                ((s.grid.step / arm.map.grid().params.voxel + 1e-9).floor() as u32).max(1)
            };
            let tt = Instant::now();
            let runs = arm.runs(pool);
            trace(&format!("run table pool {pool}: {} runs", runs.len()), &tt);
            let input = VoteInput {
                arm,
                world_from_t0: &poses,
                weights: &w,
                h0,
                mounts: &s.mounts,
                grid: &s.grid,
            };
            let h = vote_with(&input, &runs);
            trace(
                &format!(
                    "votes port {} ({side}): {} runs visited, {} poses × {} mounts × {} yaws, {} bins",
                    port.port,
                    if std::env::var_os("TROCAR_TRACE").is_some() {
                        super::vote::run_work(
                            &input,
                            &runs,
                        )
                    } else {
                        0
                    },
                    poses.len(),
                    s.mounts.len(),
                    s.grid.n_yaw(),
                    s.grid.len()
                ),
                &tt,
            );
            h
        })
    })
}

pub(crate) fn port_list(s: &Setup) -> Vec<(usize, Side)> {
    Side::BOTH
        .iter()
        .filter_map(|&side| s.ports[side.index()].map(|p| (p.port, side)))
        .collect()
}

/// Exact-objective coverage per arm at a base (diagnostic for every method).
pub(crate) fn coverage(
    s: &Setup,
    h0: f64,
    base: &BasePose,
    table_height: f64,
    mounts: &[Mount; 2],
) -> [Option<f64>; 2] {
    Side::BOTH.map(|side| {
        let port = s.ports[side.index()]?;
        let set = MountSet {
            mounts: vec![mounts[side.index()]],
            default: 0,
        };
        let obj = ArmObjective::new(s.model.arm(side), port, &set, h0);
        let c = obj.counts(base.x, base.y, base.yaw, base.z - table_height, 1);
        (obj.n_targets() > 0).then(|| c[0] as f64 / obj.n_targets() as f64)
    })
}

pub(crate) fn infeasible(
    method: Method,
    procedure: &Procedure,
    reason: String,
    t: Instant,
) -> Placement {
    Placement {
        method,
        procedure: procedure.name.clone(),
        status: Status::Infeasible { reason },
        table_height: f64::NAN,
        humanoids: Vec::new(),
        robots_clear: None,
        seconds: t.elapsed().as_secs_f64(),
        warm_start: false,
    }
}

pub(crate) fn placed<'a>(
    s: &'a Setup<'a>,
    base: BasePose,
    mounts: &[Mount; 2],
) -> PlacedHumanoid<'a> {
    PlacedHumanoid {
        model: s.model,
        base,
        arms: Side::BOTH
            .map(|side| s.ports[side.index()].map(|p| (p, mounts[side.index()].ee_from_t0()))),
    }
}

pub(crate) fn clear_at(setups: &[Setup], out: &Placement, h0: f64, opts: &ExactOptions) -> bool {
    let caps: Vec<_> = setups
        .iter()
        .zip(&out.humanoids)
        .map(|(s, h)| humanoid_capsules(&placed(s, h.base, &h.mounts), h0, out.table_height, opts))
        .collect();
    robots_clear(&caps)
}

/// Votes and per-cell decode of every humanoid.
pub(crate) fn decoded(setups: &[Setup], h0: f64, o: &PlanOptions) -> Vec<Vec<CellBest>> {
    setups
        .iter()
        .map(|s| {
            let [hl, hr] = votes(s, h0, o);
            best_per_cell(hl.as_ref(), hr.as_ref(), s.grid.len(), s.mounts.default)
        })
        .collect()
}

pub(crate) fn cells<'a>(setups: &'a [Setup], best: &'a [Vec<CellBest>]) -> Vec<HumanoidCells<'a>> {
    setups
        .iter()
        .zip(best)
        .map(|(s, b)| HumanoidCells {
            grid: &s.grid,
            best: b,
            region: &s.region,
        })
        .collect()
}

pub(crate) fn objective<'a>(s: &'a Setup<'a>, h0: f64, balance: f64) -> HumanoidObjective<'a> {
    objective_on(s, s.ports, h0, balance)
}

/// [`objective`] on other targets of the humanoid's ports (the coarse scan's subsample).
pub(crate) fn objective_on<'a>(
    s: &'a Setup<'a>,
    ports: [Option<&PortTargets>; 2],
    h0: f64,
    balance: f64,
) -> HumanoidObjective<'a> {
    HumanoidObjective {
        arms: Side::BOTH.map(|side| {
            ports[side.index()]
                .map(|port| ArmObjective::new(s.model.arm(side), port, &s.mounts, h0))
        }),
        allowed: if s.mounts.len() >= 64 {
            u64::MAX
        } else {
            (1u64 << s.mounts.len()) - 1
        },
        default_mount: s.mounts.default,
        region: &s.region,
        balance,
    }
}

/// Every tuple (k_0, …, k_{n−1}) with k_i < lens[i], in lexicographic order (one candidate per
/// humanoid).
pub(crate) fn index_tuples(lens: impl Iterator<Item = usize>) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![vec![]];
    for n in lens {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                (0..n).map(move |k| {
                    let mut v = prefix.clone();
                    v.push(k);
                    v
                })
            })
            .collect();
    }
    out
}

/// Humanoid `hi`'s result at a search candidate with the table at `table_height`: its base, best
/// mounts, ports, the method's `score` and the map coverage there.
pub(crate) fn placed_candidate(
    hi: usize,
    s: &Setup,
    c: &Candidate,
    table_height: f64,
    h0: f64,
    score: f64,
) -> HumanoidPlacement {
    let mounts = [s.mounts.mounts[c.mounts[0]], s.mounts.mounts[c.mounts[1]]];
    let base = BasePose {
        x: c.x,
        y: c.y,
        z: c.r + table_height,
        yaw: c.yaw,
    };
    HumanoidPlacement {
        humanoid: hi,
        robot: s.model.name().to_string(),
        base,
        mounts,
        ports: port_list(s),
        score: Some(score),
        map_coverage: coverage(s, h0, &base, table_height, &mounts),
        note: None,
    }
}
