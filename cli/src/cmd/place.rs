//! `trocar place`: where the humanoids of a procedure stand, the table height and the tool mounts, with
//! per-port predicted (map) and IK-verified reach. Also the shared machinery of `trocar reproduce`:
//! map loading, target sampling, planning and evaluation.

use crate::util::{at_most, load_robot, print_json};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use trocar::capmap::cache::{cache_dir, load_or_build, CacheOutcome};
use trocar::capmap::{BuildEvent, BuildOptions, GridParams};
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator, PortReach};
use trocar::placement::method::{check_robots, plan, Method, Placement, PlanOptions, Problem};
use trocar::placement::mount::Mount;
use trocar::placement::shortfall::{explain_port, Shortfall};
use trocar::placement::targets::{ConeTargets, TargetGenerator, TaskTargets, OPTIMIZATION_SALT};
use trocar::placement::RobotModel;
use trocar::robot::Side;
use trocar::task::procedure::Procedure;
use trocar::task::stance::StanceScene;

/// Most tool-tip targets per port (`--samples`, `--verify`; also `reproduce --samples`).
pub const MAX_TARGETS: u64 = 100_000;

#[derive(Args)]
pub struct PlaceArgs {
    /// Procedure name (config/procedures/<name>.yaml) or path to a procedure YAML.
    #[arg(long)]
    pub procedure: String,
    /// One robot per humanoid of the procedure, comma-separated (names under robots/ or paths).
    #[arg(long)]
    pub robots: String,
    /// every-port (default) | exact | base-mount | base | heuristic.
    #[arg(long)]
    pub method: Option<String>,
    /// Tool-tip targets per port for the IK-verified reach (reference: 10⁴; at most 10⁵).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Seed of the targets (evaluation set; the optimization subsample derives from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Placement options (YAML or JSON; see `trocar::placement::method::PlanOptions`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Quick maps (coarse grid) and a coarse search: for tests and CI.
    #[arg(long)]
    pub quick: bool,
    /// Also re-evaluate the first N targets of every port from scratch (fresh IK, random restarts,
    /// no map) as an audit of the reported reach (at most 10⁵).
    #[arg(long, default_value_t = 0)]
    pub verify: usize,
    /// Re-plan from a previous `trocar place --json` output of the same robots, procedure and
    /// table (the every-port method): its stances, mounts and assignment are the start, and a
    /// cold plan is made when they no longer fit.
    #[arg(long)]
    pub warm_from: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// Capability-map settings of a run.
#[derive(Debug, Clone, Copy)]
pub struct MapSettings {
    pub grid: GridParams,
    pub samples: u64,
}

impl MapSettings {
    /// Full runs: the reference grid (2 cm voxels, 100 directions, 12 rolls), 2²⁸ samples.
    /// Quick runs: 5 cm, 50 directions, 8 rolls, 2²³ samples (a different cache file).
    pub fn new(quick: bool) -> MapSettings {
        if quick {
            MapSettings {
                grid: GridParams {
                    voxel: 0.05,
                    directions: 50,
                    rolls: 8,
                },
                samples: 1 << 23,
            }
        } else {
            MapSettings {
                grid: GridParams::default(),
                samples: 1 << 28,
            }
        }
    }
}

/// Plan options of a run: defaults, coarser for quick runs, then the config file.
pub fn plan_options(
    method: Option<Method>,
    quick: bool,
    config: Option<&PathBuf>,
) -> Result<PlanOptions> {
    let mut o = match config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            PlanOptions::from_yaml(&text)
                .with_context(|| format!("{}: invalid placement options", p.display()))?
        }
        None => {
            let mut o = PlanOptions::default();
            if quick {
                o.optimization_samples = 120;
                o.vote_targets = 60;
                o.grid.step = 0.08;
                o.grid.yaw_step_deg = 15.0;
                o.grid.height_step = 0.05;
                o.exact.shortlist = 10;
                o.exact.fine_starts = 3;
                o.exact.refine_starts = 2;
                o.exact.table_heights = 2;
                o.exact.min_step = 0.01;
                o.exact.min_yaw_step_deg = 1.0;
            }
            o
        }
    };
    if let Some(m) = method {
        o.method = m;
    }
    Ok(o)
}

/// Evaluation options of a run. Quick runs use coarse maps, whose representative configurations
/// are poor IK seeds, so they get a bigger random-start budget (their targets are few).
pub fn eval_options(samples: usize, quick: bool) -> EvalOptions {
    let mut o = EvalOptions {
        samples,
        ..EvalOptions::default()
    };
    if quick {
        o.attempts = 256;
    }
    if let Some(a) = std::env::var("TROCAR_EVAL_ATTEMPTS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        o.attempts = a;
    }
    o
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>28} [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
        )
        .expect("valid template"),
    );
    pb.set_message(what.to_string());
    pb
}

/// Load robots by name and their left-arm maps (built and cached when missing), with progress.
pub fn load_models(
    names: &[String],
    maps: MapSettings,
) -> Result<(BTreeMap<String, Arc<RobotModel>>, f64)> {
    let t = Instant::now();
    let mut out = BTreeMap::new();
    for name in names {
        if out.contains_key(name) {
            continue;
        }
        let robot = load_robot(name)?;
        let opts = BuildOptions {
            grid: maps.grid,
            samples: Some(maps.samples),
            ..BuildOptions::default()
        };
        let pb = bar(maps.samples, &format!("map {name} (left arm)"));
        let progress = |e: BuildEvent| {
            if let BuildEvent::Progress { samples } = e {
                pb.set_position(samples.min(maps.samples));
            }
        };
        let (map, outcome) = load_or_build(&cache_dir(), &robot, Side::Left, &opts, &progress)
            .with_context(|| format!("capability map of robot '{name}'"))?;
        match outcome {
            CacheOutcome::Loaded(p) => {
                pb.finish_with_message(format!("map {name}: loaded {}", p.display()));
            }
            CacheOutcome::Built { path, refused } => {
                if let Some(e) = refused {
                    eprintln!("trocar: refused the cached map ({e}); rebuilt it");
                }
                pb.finish_with_message(format!("map {name}: built {}", path.display()));
            }
        }
        let model = RobotModel::new(robot, Arc::new(map))?;
        out.insert(name.clone(), Arc::new(model));
    }
    Ok((out, t.elapsed().as_secs_f64()))
}

/// The optimization subsample and the evaluation set of a procedure.
pub fn sample_targets(
    procedure: &Procedure,
    samples: usize,
    optimization: usize,
    seed: u64,
) -> Result<(TaskTargets, TaskTargets)> {
    let g = ConeTargets::default();
    let eval = g.generate(procedure, samples, seed)?;
    let opt = g.generate(procedure, optimization, seed ^ OPTIMIZATION_SALT)?;
    Ok((opt, eval))
}

/// Evaluate every port of a feasible placement (empty when infeasible); the procedure's tools
/// give the continuous shaft roll.
pub fn evaluate(
    placement: &Placement,
    models: &[&RobotModel],
    procedure: &Procedure,
    eval: &TaskTargets,
    opts: &EvalOptions,
    seed: u64,
    tick: &dyn Fn(),
) -> Vec<PortReach> {
    let ev = IkEvaluator::new(opts.clone(), seed)
        .with_tools(procedure.tools.clone())
        .with_scene(StanceScene::new(procedure));
    let done: Result<_, std::convert::Infallible> =
        evaluate_placement(&ev, placement, models, eval, |_| {
            tick();
            Ok(())
        });
    done.unwrap_or_else(|e| match e {})
}

fn mount_json(m: &Mount) -> Value {
    json!({
        "rpy": [m.roll, m.pitch, m.yaw],
        "rpy_deg": m.rpy_deg(),
        "translation": m.translation,
    })
}

/// Ports under this IK-verified reach get a breakdown of their unreached targets.
pub const SHORTFALL_BELOW: f64 = 0.9;

/// Unreached targets classified per port under [`SHORTFALL_BELOW`].
const SHORTFALL_TARGETS: usize = 200;

/// Why each port under [`SHORTFALL_BELOW`] falls short (by port id).
pub fn shortfalls(
    placement: &Placement,
    models: &[&RobotModel],
    eval: &TaskTargets,
    reach: &[PortReach],
    opts: &EvalOptions,
) -> BTreeMap<usize, Shortfall> {
    let mut out = BTreeMap::new();
    for r in reach.iter().filter(|r| r.rate < SHORTFALL_BELOW) {
        let Some(port) = eval.port(r.port) else {
            continue;
        };
        let h = &placement.humanoids[r.humanoid];
        out.insert(
            r.port,
            explain_port(
                models[r.humanoid].arm(r.arm),
                &h.base.world_from_base(),
                &h.mounts[r.arm.index()],
                port,
                placement.table_height - eval.h0,
                r,
                opts,
                SHORTFALL_TARGETS,
            ),
        );
    }
    out
}

/// The `place --json` document.
pub fn placement_json(
    placement: &Placement,
    reach: &[PortReach],
    shortfall: &BTreeMap<usize, Shortfall>,
    eval: &EvalOptions,
    seed: u64,
    timings: Value,
) -> Value {
    let humanoids: Vec<Value> = placement
        .humanoids
        .iter()
        .map(|h| {
            let ports: Vec<Value> = h
                .ports
                .iter()
                .map(|(id, side)| {
                    let r = reach.iter().find(|r| r.port == *id);
                    json!({
                        "port": id,
                        "arm": side,
                        "predicted": r.map(|r| r.predicted),
                        "reach": r.map(|r| r.rate),
                        "reached": r.map(|r| r.reached),
                        "reach_clear_of_patient_and_table": r.and_then(|r| r.rate_clear),
                        "ik_attempts": r.map(|r| r.ik_attempts),
                        "seconds": r.map(|r| r.seconds),
                        "samples": r.map(|r| r.samples),
                        "map_coverage_optimization": h.map_coverage[side.index()],
                        "shortfall": shortfall.get(id),
                    })
                })
                .collect();
            json!({
                "humanoid": h.humanoid,
                "robot": h.robot,
                "base": {"x": h.base.x, "y": h.base.y, "z": h.base.z, "yaw": h.base.yaw, "yaw_deg": h.base.yaw.to_degrees()},
                "mounts": {"left": mount_json(&h.mounts[0]), "right": mount_json(&h.mounts[1])},
                "score": h.score,
                "note": h.note,
                "ports": ports,
            })
        })
        .collect();
    let (status, reason) = match &placement.status {
        trocar::placement::method::Status::Feasible => ("feasible", Value::Null),
        trocar::placement::method::Status::Infeasible { reason } => ("infeasible", json!(reason)),
    };
    json!({
        "procedure": placement.procedure,
        "method": placement.method,
        "status": status,
        "reason": reason,
        "table_height": if placement.table_height.is_finite() { json!(placement.table_height) } else { Value::Null },
        "humanoids": humanoids,
        "robots_clear": placement.robots_clear,
        "warm_start": placement.warm_start,
        "evaluation": {
            "samples": eval.samples,
            "seed": seed,
            "tolerance": {"position_m": eval.position_tolerance, "angle_deg": eval.angle_tolerance_deg},
        },
        "seconds": timings,
    })
}

pub fn run(a: PlaceArgs) -> Result<()> {
    let t = Instant::now();
    let procedure = Procedure::load_named(&a.procedure)?;
    let names: Vec<String> = a
        .robots
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if names.is_empty() {
        bail!("--robots: give one robot per humanoid, comma-separated");
    }
    check_robots(&procedure, names.len())?;
    let method = a.method.as_deref().map(str::parse::<Method>).transpose()?;
    let mut opts = plan_options(method, a.quick, a.config.as_ref())?;
    if let Some(path) = &a.warm_from {
        if opts.method != Method::EveryPort {
            bail!("--warm-from: only the every-port method re-plans from a previous plan");
        }
        opts.warm_start = Some(std::sync::Arc::new(super::warm::read(path)?));
    }
    let samples = a.samples.unwrap_or(if a.quick { 500 } else { 10_000 });
    if samples == 0 {
        bail!("--samples must be positive");
    }
    at_most("--samples", samples as u64, MAX_TARGETS)?;
    at_most("--verify", a.verify as u64, MAX_TARGETS)?;
    let (models, map_s) = load_models(&names, MapSettings::new(a.quick))?;
    let t_targets = Instant::now();
    let (opt, eval) = sample_targets(&procedure, samples, opts.optimization_samples, a.seed)?;
    let targets_s = t_targets.elapsed().as_secs_f64();
    let robots: Vec<&RobotModel> = names.iter().map(|n| models[n].as_ref()).collect();
    let problem = Problem::new(&procedure, robots.clone(), &opt)?;
    let placement = plan(&problem, &opts)?;
    let eo = eval_options(samples, a.quick);
    let pb = bar(eval.ports.len() as u64, "IK-verified reach (ports)");
    let t_eval = Instant::now();
    let reach = evaluate(&placement, &robots, &procedure, &eval, &eo, a.seed, &|| {
        pb.inc(1);
    });
    pb.finish_and_clear();
    let mut fresh: BTreeMap<usize, f64> = BTreeMap::new();
    if a.verify > 0 && placement.feasible() {
        for port in &eval.ports {
            let h = &placement.humanoids[port.humanoid];
            let r = trocar::placement::evaluate::fresh_reach(
                robots[port.humanoid].arm(port.arm),
                &h.base.world_from_base(),
                &h.mounts[port.arm.index()],
                port,
                &eval,
                placement.table_height,
                a.verify,
                32,
                &eval_options(samples, a.quick),
                a.seed,
            );
            fresh.insert(port.port, r);
        }
    }
    let shortfall = shortfalls(&placement, &robots, &eval, &reach, &eo);
    let timings = json!({
        "maps": map_s,
        "targets": targets_s,
        "plan": placement.seconds,
        "evaluate": t_eval.elapsed().as_secs_f64(),
        "total": t.elapsed().as_secs_f64(),
    });
    if a.json {
        let mut v = placement_json(&placement, &reach, &shortfall, &eo, a.seed, timings);
        if a.verify > 0 {
            v["verify"] = json!({"targets": a.verify, "attempts_per_candidate": 32,
                "fresh_reach": fresh.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>()});
        }
        print_json(&v);
        return Ok(());
    }
    println!(
        "{} — {} ({} robots), {} targets per port, seed {}",
        procedure.name,
        placement.method.label(),
        names.join(", "),
        samples,
        a.seed
    );
    match &placement.status {
        trocar::placement::method::Status::Infeasible { reason } => {
            println!("no feasible placement: {reason}");
            return Ok(());
        }
        trocar::placement::method::Status::Feasible => {}
    }
    println!("table height {:.3} m", placement.table_height);
    for h in &placement.humanoids {
        println!(
            "humanoid {} ({}): base x {:.3} y {:.3} z {:.3} m, yaw {:.1}°",
            h.humanoid,
            h.robot,
            h.base.x,
            h.base.y,
            h.base.z,
            h.base.yaw.to_degrees()
        );
        for side in Side::BOTH {
            let m = &h.mounts[side.index()];
            let d = m.rpy_deg();
            println!(
                "  {side:>5} mount rpy ({:.0}, {:.0}, {:.0})° translation {:?}",
                d[0], d[1], d[2], m.translation
            );
        }
        for (id, side) in &h.ports {
            if let Some(r) = reach.iter().find(|r| r.port == *id) {
                println!(
                    "  port {id} ({side} arm): predicted {:.1}%, IK-verified {:.1}% ({}/{}){}{}",
                    100.0 * r.predicted,
                    100.0 * r.rate,
                    r.reached,
                    r.samples,
                    r.rate_clear
                        .map(|c| format!(", clear of patient and table {:.1}%", 100.0 * c))
                        .unwrap_or_default(),
                    fresh
                        .get(id)
                        .map(|f| format!("; fresh IK on {} targets {:.1}%", a.verify, 100.0 * f))
                        .unwrap_or_default()
                );
            }
        }
    }
    for s in shortfall.values() {
        println!("  {}", s.summary);
    }
    if let Some(c) = placement.robots_clear {
        println!("robots clear of each other at representative poses: {c}");
    }
    if a.warm_from.is_some() {
        println!(
            "{}",
            if placement.warm_start {
                "re-planned from the previous plan (warm start)"
            } else {
                "the previous plan did not fit this goal or fell short: planned from scratch"
            }
        );
    }
    println!(
        "IK tolerance {} mm, {}°; plan {:.2} s, evaluation {:.1} s, maps {:.1} s",
        eo.position_tolerance * 1e3,
        eo.angle_tolerance_deg,
        placement.seconds,
        timings["evaluate"].as_f64().unwrap_or(0.0),
        map_s
    );
    Ok(())
}
