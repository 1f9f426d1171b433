//! The placement methods and [`plan`], which runs one on a procedure.
//!
//! | [`Method`] | what | reference |
//! |---|---|---|
//! | `heuristic` | Sec. IV-C formula, default mount | *Heuristic* |
//! | `base` | votes H with the default mount only, decode | *Optimize Base* |
//! | `base-mount` | votes H over the mount set, decode (eq. decode_bimanual) | *Optimize Base+Mount* |
//! | `exact` | exact objective, coarse-to-fine search, joint placement ([`super::exact`]) | beyond |
//!
//! Options ([`PlanOptions`]) deserialize from YAML or JSON, e.g.
//! ```yaml
//! method: base-mount      # heuristic | base | base-mount | exact
//! optimization_samples: 300
//! grid: { step: 0.05, yaw_step_deg: 10, height_step: 0.04 }
//! mounts: { range_deg: 30, step_deg: 15 }
//! ```
//! The seams are small traits: [`super::targets::TargetGenerator`] (where targets come from),
//! [`super::evaluate::Evaluator`] (how reach is measured) and [`super::evaluate::IkSolver`].
//!
//! Every humanoid of a procedure shares the table (one table height). The vote methods choose the
//! humanoids' bins jointly with [`super::decode::choose`] (footprint spacing); the exact method also
//! keeps the robots' arms apart.

use super::base_grid::{BaseGrid, BaseGridOptions};
use super::decode::{best_cells, best_per_cell, choose, choose_at, CellBest, HumanoidCells};
use super::exact::{
    coarse_scan, humanoid_capsules, pattern_search, robots_clear, search, ArmObjective, Candidate,
    ExactOptions, Feasible, HumanoidObjective, PlacedHumanoid,
};
use super::heuristic::{heuristic_formula, heuristic_heights};
use super::mount::{Mount, MountOptions, MountSet};
use super::targets::{PortTargets, TaskTargets};
use super::vote::{vote_with, voters, ScoreMatrix, VoteInput, Weighting};
use super::{PlacementError, RobotModel};
use crate::robot::Side;
use crate::task::base_region::{bases_clear, BasePose, BaseRegion, Rect2};
use crate::task::procedure::Procedure;
use nalgebra::{Isometry3, Vector2};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A placement method (tagged by name in YAML and on the CLI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Heuristic,
    Base,
    BaseMount,
    Exact,
}

impl Method {
    pub const ALL: [Method; 4] = [
        Method::Heuristic,
        Method::Base,
        Method::BaseMount,
        Method::Exact,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Heuristic => "heuristic",
            Method::Base => "base",
            Method::BaseMount => "base-mount",
            Method::Exact => "exact",
        }
    }

    /// The row label of Table II.
    pub fn label(self) -> &'static str {
        match self {
            Method::Heuristic => "Heuristic",
            Method::Base => "Optimize Base",
            Method::BaseMount => "Optimize Base+Mount",
            Method::Exact => "Exact objective (ours)",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = PlacementError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "heuristic" => Ok(Method::Heuristic),
            "base" => Ok(Method::Base),
            "base-mount" | "base+mount" => Ok(Method::BaseMount),
            "exact" => Ok(Method::Exact),
            o => Err(PlacementError::options(
                "method",
                format!("unknown method '{o}' (heuristic, base, base-mount, exact)"),
            )),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything a placement run is told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanOptions {
    pub method: Method,
    pub grid: BaseGridOptions,
    pub mounts: MountOptions,
    pub exact: ExactOptions,
    /// Optimization targets per port (the evaluation set is separate).
    pub optimization_samples: usize,
    /// Best bins per humanoid and table height considered when pairing humanoids.
    pub pair_top_k: usize,
    /// Vote weight of a tool-base target (the vote methods).
    pub weighting: Weighting,
    /// Optimization targets per port that vote (a prefix of the optimization sample; the exact
    /// objective uses them all).
    pub vote_targets: usize,
    /// Tool-base candidates per target that vote (evenly spaced; 0: all).
    pub vote_candidates: usize,
    /// Pool factor of the map voxels in the votes (0: the largest with pooled voxels no bigger than
    /// a base cell; 1: exact).
    pub vote_pool: u32,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            method: Method::BaseMount,
            grid: BaseGridOptions::default(),
            mounts: MountOptions::default(),
            exact: ExactOptions::default(),
            optimization_samples: 300,
            pair_top_k: 256,
            weighting: Weighting::default(),
            vote_targets: 64,
            vote_candidates: 4,
            vote_pool: 0,
        }
    }
}

impl PlanOptions {
    /// Options from YAML (or JSON); unknown fields are refused.
    pub fn from_yaml(text: &str) -> Result<PlanOptions, PlacementError> {
        serde_yaml::from_str(text).map_err(|e| PlacementError::options("config", e.to_string()))
    }
}

/// A procedure with its humanoids and optimization targets.
pub struct Problem<'a> {
    pub procedure: &'a Procedure,
    /// The robot of each humanoid (index = the procedure's `humanoid`).
    pub robots: Vec<&'a RobotModel>,
    /// Optimization targets of every port.
    pub targets: &'a TaskTargets,
}

impl<'a> Problem<'a> {
    /// Check that the robots fit the procedure: one robot per humanoid, at most two ports each.
    pub fn new(
        procedure: &'a Procedure,
        robots: Vec<&'a RobotModel>,
        targets: &'a TaskTargets,
    ) -> Result<Problem<'a>, PlacementError> {
        check_robots(procedure, robots.len())?;
        Ok(Problem {
            procedure,
            robots,
            targets,
        })
    }

    /// The targets of the port held by `side` of humanoid `h`.
    pub fn port(&self, h: usize, side: Side) -> Option<&'a PortTargets> {
        self.targets.arm_port(h, side)
    }
}

/// The robot count a procedure needs: errors when it has more ports than the robots have arms, or
/// assigns its ports to a different number of humanoids.
pub fn check_robots(procedure: &Procedure, robots: usize) -> Result<(), PlacementError> {
    if procedure.ports.len() > 2 * robots {
        return Err(PlacementError::TooManyPorts {
            procedure: procedure.name.clone(),
            ports: procedure.ports.len(),
            robots,
            arms: 2 * robots,
        });
    }
    let needed = procedure.humanoid_count();
    if needed != robots {
        return Err(PlacementError::RobotCount {
            procedure: procedure.name.clone(),
            needed,
            given: robots,
        });
    }
    Ok(())
}

/// A base pose on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Base {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// rad
    pub yaw: f64,
}

impl From<BasePose> for Base {
    fn from(b: BasePose) -> Base {
        Base {
            x: b.x,
            y: b.y,
            z: b.z,
            yaw: b.yaw,
        }
    }
}

impl Base {
    pub fn pose(&self) -> BasePose {
        BasePose {
            x: self.x,
            y: self.y,
            z: self.z,
            yaw: self.yaw,
        }
    }

    pub fn world_from_base(&self) -> Isometry3<f64> {
        self.pose().world_from_base()
    }
}

/// One humanoid's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanoidPlacement {
    pub humanoid: usize,
    pub robot: String,
    pub base: Base,
    /// Mount of the left and the right arm (the default mount for an arm without a port).
    pub mounts: [Mount; 2],
    /// (port id, arm).
    pub ports: Vec<(usize, Side)>,
    /// The method's own score of this humanoid (votes for the vote methods, the exact objective
    /// for `exact`, None for the heuristic).
    pub score: Option<f64>,
    /// Exact objective of this base (fraction of optimization targets covered by the map, per arm
    /// with a port: left, right).
    pub map_coverage: [Option<f64>; 2],
    /// What the method had to adjust, if anything (e.g. the heuristic's projection into S_B).
    pub note: Option<String>,
}

/// Whether a placement was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum Status {
    Feasible,
    /// No feasible placement (like the reference's blank cells): why.
    Infeasible {
        reason: String,
    },
}

/// The result of [`plan`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Placement {
    pub method: Method,
    pub procedure: String,
    #[serde(flatten)]
    pub status: Status,
    pub table_height: f64,
    pub humanoids: Vec<HumanoidPlacement>,
    /// Robot–robot arm/tool overlap at the representative configurations (None: not checked).
    pub robots_clear: Option<bool>,
    pub seconds: f64,
}

impl Placement {
    pub fn feasible(&self) -> bool {
        self.status == Status::Feasible
    }
}

/// Stage timings on stderr when `TROCAR_TRACE` is set (development aid).
fn trace(what: &str, t: &Instant) {
    if std::env::var_os("TROCAR_TRACE").is_some() {
        eprintln!("[trace] {what}: {:.3} s", t.elapsed().as_secs_f64());
    }
}

/// Per-humanoid setup shared by the methods.
struct Setup<'a> {
    model: &'a RobotModel,
    ports: [Option<&'a PortTargets>; 2],
    region: BaseRegion,
    grid: BaseGrid,
    mounts: MountSet,
}

/// The window of floor where a base can reach any of the humanoid's targets.
fn window(model: &RobotModel, ports: &[Option<&PortTargets>; 2], step: f64) -> Option<Rect2> {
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

fn setups<'a>(problem: &Problem<'a>, opts: &PlanOptions) -> Result<Vec<Setup<'a>>, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    let mut out = Vec::new();
    for (h, model) in problem.robots.iter().enumerate() {
        let cfg = &model.robot.config;
        let region = BaseRegion::for_robot(p, h0, cfg)?;
        // S_B itself must not be empty (bad input): some cell of the room admits some yaw.
        let yaws: Vec<f64> = (0..8)
            .map(|k| k as f64 * std::f64::consts::FRAC_PI_4)
            .collect();
        if region.grid(opts.grid.step.max(0.05), &yaws)?.is_empty() {
            return Err(PlacementError::EmptyRegion {
                procedure: p.name.clone(),
                robot: model.name().to_string(),
                reason: format!(
                    "no footprint {:.2} × {:.2} m fits in the room x {:?}, y {:?} at {:.2} m from the table",
                    cfg.footprint.length, cfg.footprint.width, p.room.x, p.room.y, p.room.table_clearance
                ),
            });
        }
        let ports = [problem.port(h, Side::Left), problem.port(h, Side::Right)];
        let win = window(model, &ports, opts.grid.step).unwrap_or(region.room);
        let grid = BaseGrid::for_robot(&region, win, p, cfg, &opts.grid)?;
        let t = cfg.tool_mount.translation;
        let mounts = match opts.method {
            Method::Heuristic | Method::Base => MountSet::default_only(t),
            Method::BaseMount | Method::Exact => MountSet::new(&opts.mounts, t)?,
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

/// H^L and H^R of one humanoid (None for an arm without a port).
fn votes(s: &Setup, h0: f64, o: &PlanOptions) -> [Option<ScoreMatrix>; 2] {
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

fn port_list(s: &Setup) -> Vec<(usize, Side)> {
    Side::BOTH
        .iter()
        .filter_map(|&side| s.ports[side.index()].map(|p| (p.port, side)))
        .collect()
}

/// Exact-objective coverage per arm at a base (diagnostic for every method).
fn coverage(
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

fn infeasible(method: Method, procedure: &Procedure, reason: String, t: Instant) -> Placement {
    Placement {
        method,
        procedure: procedure.name.clone(),
        status: Status::Infeasible { reason },
        table_height: f64::NAN,
        humanoids: Vec::new(),
        robots_clear: None,
        seconds: t.elapsed().as_secs_f64(),
    }
}

/// Run `opts.method` on `problem`.
pub fn plan(problem: &Problem, opts: &PlanOptions) -> Result<Placement, PlacementError> {
    let t = Instant::now();
    let setups = setups(problem, opts)?;
    trace("setup", &t);
    let h0 = problem.targets.h0;
    let out = match opts.method {
        Method::Heuristic => plan_heuristic(problem, &setups, t),
        Method::Base | Method::BaseMount => plan_votes(problem, &setups, opts, t),
        Method::Exact => plan_exact(problem, &setups, opts, t),
    };
    let mut out = out?;
    trace("method", &t);
    // Robot–robot check of the result (all methods; the exact method already enforced it).
    if out.feasible() && out.robots_clear.is_none() {
        out.robots_clear = Some(clear_at(&setups, &out, h0, &opts.exact));
    }
    trace("robot-robot check", &t);
    out.seconds = t.elapsed().as_secs_f64();
    Ok(out)
}

fn placed<'a>(s: &'a Setup<'a>, base: BasePose, mounts: &[Mount; 2]) -> PlacedHumanoid<'a> {
    PlacedHumanoid {
        model: s.model,
        base,
        arms: Side::BOTH
            .map(|side| s.ports[side.index()].map(|p| (p, mounts[side.index()].ee_from_t0()))),
    }
}

fn clear_at(setups: &[Setup], out: &Placement, h0: f64, opts: &ExactOptions) -> bool {
    let caps: Vec<_> = setups
        .iter()
        .zip(&out.humanoids)
        .map(|(s, h)| {
            humanoid_capsules(
                &placed(s, h.base.pose(), &h.mounts),
                h0,
                out.table_height,
                opts,
            )
        })
        .collect();
    robots_clear(&caps)
}

fn plan_heuristic(
    problem: &Problem,
    setups: &[Setup],
    t: Instant,
) -> Result<Placement, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    // Each humanoid's formula; the shared table height is the mean of what each asks for.
    let mut bases = Vec::new();
    let mut wanted = Vec::new();
    for s in setups {
        let poses = |side: Side| -> Vec<Isometry3<f64>> {
            s.ports[side.index()]
                .map(|p| p.tool_bases().copied().collect())
                .unwrap_or_default()
        };
        let Some((pb, yaw)) = heuristic_formula(
            &poses(Side::Left),
            &poses(Side::Right),
            &s.model.arm(Side::Left).map_centre,
        ) else {
            return Ok(infeasible(
                Method::Heuristic,
                p,
                "the heuristic has no targets or no mean tool direction".into(),
                t,
            ));
        };
        let (h, _) = heuristic_heights(&s.grid, pb.z, h0);
        wanted.push(h);
        bases.push((pb, yaw));
    }
    let [lo, hi] = p.table.height_range;
    let table_height = (wanted.iter().sum::<f64>() / wanted.len() as f64).clamp(lo, hi);
    let mut humanoids: Vec<HumanoidPlacement> = Vec::new();
    let mut placed_fp: Vec<(crate::robot::Footprint, BasePose)> = Vec::new();
    for (i, (s, (pb, yaw))) in setups.iter().zip(&bases).enumerate() {
        let z_lo = s.grid.standing_z - s.grid.crouches.last().copied().unwrap_or(0.0);
        let z_hi = s.grid.standing_z - s.grid.crouches[0];
        let z = (pb.z - h0 + table_height).clamp(z_lo, z_hi);
        let fp = s.model.robot.config.footprint;
        let feas = Feasible {
            region: &s.region,
            footprint: fp,
            others: &placed_fp,
            spacing: p.room.robot_spacing,
        };
        // The formula's base; when it violates S_B (on the table) or the spacing, the nearest
        // admissible position with the same yaw (documented deviation, reported in `note`).
        let Some((x, y, moved)) = nearest_feasible(&feas, pb.x, pb.y, *yaw, 1.5) else {
            return Ok(infeasible(
                Method::Heuristic,
                p,
                format!(
                    "humanoid {i} ({}): no admissible base within 1.5 m of the heuristic's ({:.3}, {:.3}) m at yaw {:.1}°",
                    s.model.name(),
                    pb.x,
                    pb.y,
                    yaw.to_degrees()
                ),
                t,
            ));
        };
        let base = BasePose { x, y, z, yaw: *yaw };
        let note = (moved > 0.0).then(|| {
            format!(
                "the formula's base ({:.3}, {:.3}) m violates S_B or the spacing; moved {:.3} m to the nearest admissible position (same yaw)",
                pb.x, pb.y, moved
            )
        });
        let t_mount = s.model.robot.config.tool_mount.translation;
        let mounts = [Mount::identity(t_mount), Mount::identity(t_mount)];
        placed_fp.push((fp, base));
        humanoids.push(HumanoidPlacement {
            humanoid: i,
            robot: s.model.name().to_string(),
            base: base.into(),
            mounts,
            ports: port_list(s),
            score: None,
            map_coverage: coverage(s, h0, &base, table_height, &mounts),
            note,
        });
    }
    Ok(Placement {
        method: Method::Heuristic,
        procedure: p.name.clone(),
        status: Status::Feasible,
        table_height,
        humanoids,
        robots_clear: None,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The nearest (x, y) to (x0, y0) within `radius` that is feasible at `yaw` (rings of 1 cm), with the
/// distance moved; (x0, y0) itself when feasible.
fn nearest_feasible(
    f: &Feasible,
    x0: f64,
    y0: f64,
    yaw: f64,
    radius: f64,
) -> Option<(f64, f64, f64)> {
    if f.ok(x0, y0, yaw) {
        return Some((x0, y0, 0.0));
    }
    let step = 0.01;
    let rings = (radius / step).ceil() as usize;
    for k in 1..=rings {
        let r = k as f64 * step;
        let n = ((std::f64::consts::TAU * r / step).ceil() as usize).max(8);
        for j in 0..n {
            let a = std::f64::consts::TAU * j as f64 / n as f64;
            let (x, y) = (x0 + r * a.cos(), y0 + r * a.sin());
            if f.ok(x, y, yaw) {
                return Some((x, y, r));
            }
        }
    }
    None
}

/// Votes and per-cell decode of every humanoid.
fn decoded(setups: &[Setup], h0: f64, o: &PlanOptions) -> Vec<Vec<CellBest>> {
    setups
        .iter()
        .map(|s| {
            let [hl, hr] = votes(s, h0, o);
            best_per_cell(hl.as_ref(), hr.as_ref(), s.grid.len(), s.mounts.default)
        })
        .collect()
}

fn cells<'a>(setups: &'a [Setup], best: &'a [Vec<CellBest>]) -> Vec<HumanoidCells<'a>> {
    setups
        .iter()
        .zip(best)
        .map(|(s, b)| HumanoidCells {
            grid: &s.grid,
            best: b,
            footprint: s.model.robot.config.footprint,
        })
        .collect()
}

fn plan_votes(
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
                base: base.into(),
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
    })
}

fn objective<'a>(s: &'a Setup<'a>, h0: f64, balance: f64) -> HumanoidObjective<'a> {
    objective_on(s, s.ports, h0, balance)
}

/// [`objective`] on other targets of the humanoid's ports (the coarse scan's subsample).
fn objective_on<'a>(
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

fn plan_exact(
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
                footprint: s.model.robot.config.footprint,
                others: &[],
                spacing,
            };
            if eo.coarse_targets > 0 {
                let cells: Vec<(f64, f64, f64)> = (0..s.grid.planar_len())
                    .map(|m| s.grid.planar_pose(m))
                    .collect();
                short.extend(coarse_scan(
                    &coarse_objs[hi],
                    &feas,
                    &cells,
                    r,
                    eo.shortlist,
                ));
            }
            let (c, _) = search(&objs[hi], &feas, &short, r, step, yaw_step, eo);
            per.push(c);
        }
        if per.iter().any(|c| c.is_empty()) {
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
            if new > old + 1e-12 && combo_clear(setups, &trial, h0, h2, eo) {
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
        .map(|(hi, (s, c))| {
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
                base: base.into(),
                mounts,
                ports: port_list(s),
                score: Some(c.score),
                map_coverage: coverage(s, h0, &base, table_height, &mounts),
                note: None,
            }
        })
        .collect();
    Ok(Placement {
        method: Method::Exact,
        procedure: p.name.clone(),
        status: Status::Feasible,
        table_height,
        humanoids,
        robots_clear: Some(true),
        seconds: t.elapsed().as_secs_f64(),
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

fn candidate_base(c: &Candidate, table_height: f64) -> BasePose {
    BasePose {
        x: c.x,
        y: c.y,
        z: c.r + table_height,
        yaw: c.yaw,
    }
}

fn combo_clear(setups: &[Setup], combo: &[Candidate], h0: f64, h: f64, eo: &ExactOptions) -> bool {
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
    let mut combos: Vec<Vec<usize>> = vec![vec![]];
    for c in per {
        combos = combos
            .into_iter()
            .flat_map(|prefix| {
                (0..c.len()).map(move |k| {
                    let mut v = prefix.clone();
                    v.push(k);
                    v
                })
            })
            .collect();
    }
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
                bases_clear(
                    (
                        &setups[a].model.robot.config.footprint,
                        &candidate_base(&combo[a], h),
                    ),
                    (
                        &setups[b].model.robot.config.footprint,
                        &candidate_base(&combo[b], h),
                    ),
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
            .map(|j| {
                (
                    setups[j].model.robot.config.footprint,
                    candidate_base(&combo[j], h),
                )
            })
            .collect();
        let feas = Feasible {
            region: &setups[hi].region,
            footprint: setups[hi].model.robot.config.footprint,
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

/// The floor figure of a placement: tiles = the best vote count (Base+Mount votes, best yaw) of each
/// floor cell at the placement's table height, relative to each humanoid's best; the bases, ports,
/// table and patient.
pub fn floor_figure(
    problem: &Problem,
    opts: &PlanOptions,
    placement: &Placement,
    title: &str,
) -> Result<super::plot::Figure, PlacementError> {
    use super::plot::{BaseMark, Figure, PortMark, Tile};
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    let vote_opts = PlanOptions {
        method: Method::BaseMount,
        ..opts.clone()
    };
    let setups = setups(problem, &vote_opts)?;
    let best = decoded(&setups, h0, &vote_opts);
    let h = if placement.table_height.is_finite() {
        placement.table_height
    } else {
        p.table.default_height
    };
    let mut tiles = Vec::new();
    for (s, b) in setups.iter().zip(&best) {
        let g = &s.grid;
        let i = g
            .table_heights
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - h).abs().total_cmp(&(b.1 - h).abs()))
            .map_or(0, |x| x.0);
        let mut cell: std::collections::BTreeMap<(u16, u16), u64> = Default::default();
        for (rel, _) in g.rel_bins_for_table(i) {
            if rel >= g.n_rel {
                continue;
            }
            for pl in 0..g.planar_len() {
                let sc = b[g.join(pl, rel)].score;
                if sc > 0 {
                    let [ix, iy, _] = g.planar_cell(pl);
                    let e = cell.entry((ix, iy)).or_insert(0);
                    *e = (*e).max(sc);
                }
            }
        }
        let max = cell.values().copied().max().unwrap_or(1).max(1) as f64;
        for ((ix, iy), v) in cell {
            tiles.push(Tile {
                x: g.x0 + (ix as f64 + 0.5) * g.step,
                y: g.y0 + (iy as f64 + 0.5) * g.step,
                size: g.step,
                value: v as f64 / max,
            });
        }
    }
    let wt = p.world_from_table(h)?;
    let top = p.table.top;
    let table = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(a, b)| {
            let q = wt * nalgebra::Point3::new(a * top.length / 2.0, b * top.width / 2.0, 0.0);
            Vector2::new(q.x, q.y)
        })
        .collect();
    let patient = p
        .patient
        .iter()
        .map(|b| {
            let (mut lo, mut hi) = (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            );
            for c in b.solid.aabb_corners() {
                let q = wt * nalgebra::Point3::from(c);
                lo = lo.inf(&Vector2::new(q.x, q.y));
                hi = hi.sup(&Vector2::new(q.x, q.y));
            }
            [lo, Vector2::new(hi.x, lo.y), hi, Vector2::new(lo.x, hi.y)]
        })
        .collect();
    let placed = p.placed(h)?;
    let ports = placed
        .ports
        .iter()
        .map(|port| PortMark {
            position: Vector2::new(port.rcm.x, port.rcm.y),
            caption: format!(
                "{}{}",
                port.id,
                if port.arm == Side::Left { "L" } else { "R" }
            ),
            endoscope: p.tools.get(&port.tool).is_some_and(|t| t.is_passive()),
        })
        .collect();
    let bases = placement
        .humanoids
        .iter()
        .zip(&setups)
        .map(|(hp, s)| {
            let fp = s.model.robot.config.footprint;
            let rect = hp.base.pose().footprint_rect(&fp);
            let m = |i: usize| {
                let d = hp.mounts[i].rpy_deg();
                format!("({:.0},{:.0})", d[1], d[2])
            };
            BaseMark {
                corners: rect.corners(),
                position: Vector2::new(hp.base.x, hp.base.y),
                yaw: hp.base.yaw,
                caption: format!("#{} L{} R{}", hp.humanoid, m(0), m(1)),
            }
        })
        .collect();
    Ok(Figure {
        title: title.to_string(),
        tiles,
        table,
        patient,
        bases,
        ports,
        notes: vec![format!(
            "{} — table height {:.3} m; tiles: best Base+Mount vote count per floor cell (blue high, red low); mounts (pitch, yaw) deg",
            placement.method.label(),
            h
        )],
    })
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
