//! `trocar bench`: the product's timings on this machine, as one table — a cold every-port plan of
//! two humanoids, a warm re-plan after a port moved, the IK evaluation of one port, IK starts per
//! second against one solve, the capability-map build rate and the map query — with the core
//! count, so figures from different machines can be compared.

use super::place::{
    eval_options, evaluate, load_models, plan_options, sample_targets, MapSettings,
};
use crate::util::{at_most, print_json};
use anyhow::{bail, Context, Result};
use clap::Args;
use nalgebra::Vector3;
use rand::SeedableRng;
use serde_json::{json, Value};
use std::sync::Arc;
use std::time::Instant;
use trocar::capmap::{build, BuildOptions};
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{fk_all, ik, ArmScratch, IkOptions, IkTarget};
use trocar::placement::every_port::WarmStart;
use trocar::placement::method::{plan, Method, Problem};
use trocar::placement::RobotModel;
use trocar::robot::Side;
use trocar::task::procedure::Procedure;

#[derive(Args)]
pub struct BenchArgs {
    /// The robot of both humanoids.
    #[arg(long, default_value = "g1")]
    pub robot: String,
    /// Procedure name or path.
    #[arg(long, default_value = "cholecystectomy")]
    pub procedure: String,
    /// How far port 1 moves before the warm re-plan (m).
    #[arg(long, default_value_t = 0.02)]
    pub port_move: f64,
    /// Tool-tip targets of the timed port evaluation (at most 10⁵).
    #[arg(long, default_value_t = 10_000)]
    pub samples: usize,
    /// Configurations of the timed map build (at most 2³⁰).
    #[arg(long, default_value_t = 1 << 22)]
    pub build_samples: u64,
    /// Quick maps and a coarse search (for tests).
    #[arg(long)]
    pub quick: bool,
    #[arg(long)]
    pub json: bool,
}

/// One row of the table.
struct Row {
    what: String,
    value: f64,
    unit: &'static str,
}

pub fn run(a: BenchArgs) -> Result<()> {
    at_most("--samples", a.samples as u64, super::place::MAX_TARGETS)?;
    at_most("--build-samples", a.build_samples, 1 << 30)?;
    if a.samples == 0 || a.build_samples == 0 {
        bail!("--samples and --build-samples must be positive");
    }
    if !(a.port_move.is_finite() && (0.0..=0.2).contains(&a.port_move)) {
        bail!("--port-move: {} m is outside [0, 0.2]", a.port_move);
    }
    let procedure = Procedure::load_named(&a.procedure)?;
    let (models, _) = load_models(std::slice::from_ref(&a.robot), MapSettings::new(a.quick))?;
    let model = models[&a.robot].clone();
    let mut rows = plan_rows(&a, &procedure, &model)?;
    rows.extend(ik_rows(&model));
    rows.extend(map_rows(&a, &model)?);
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    if a.json {
        let v: Vec<Value> = rows
            .iter()
            .map(|r| json!({"what": r.what, "value": r.value, "unit": r.unit}))
            .collect();
        print_json(
            &json!({"robot": a.robot, "procedure": procedure.name, "cores": cores, "rows": v}),
        );
        return Ok(());
    }
    println!(
        "trocar bench: {} + {}, {}, {} cores",
        a.robot, a.robot, procedure.name, cores
    );
    println!("| what | figure |\n|---|---|");
    for r in &rows {
        println!("| {} | {} {} |", r.what, fmt(r.value), r.unit);
    }
    Ok(())
}

fn fmt(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// Cold plan, warm re-plan after port 1 moved, the cold plan of the moved goal, one port's
/// evaluation.
fn plan_rows(a: &BenchArgs, procedure: &Procedure, model: &Arc<RobotModel>) -> Result<Vec<Row>> {
    let opts = plan_options(Some(Method::EveryPort), a.quick, None)?;
    let robots = vec![model.as_ref(), model.as_ref()];
    let (opt, eval) = sample_targets(procedure, a.samples, opts.optimization_samples, 0)?;
    let cold = plan(&Problem::new(procedure, robots.clone(), &opt)?, &opts)?;
    if !cold.feasible() {
        bail!("the cold plan of {} is infeasible", procedure.name);
    }
    let mut moved = procedure.clone();
    let step = Vector3::new(a.port_move, 0.0, 0.0);
    moved.ports[0].rcm += step;
    moved.ports[0].cone.apex += step;
    let (opt_m, _) = sample_targets(&moved, 1, opts.optimization_samples, 0)?;
    let problem_m = Problem::new(&moved, robots.clone(), &opt_m)?;
    let mut warm_opts = opts.clone();
    warm_opts.warm_start = Some(Arc::new(
        WarmStart::from_placement(&cold).context("warm start of the cold plan")?,
    ));
    let warm = plan(&problem_m, &warm_opts)?;
    let cold_m = plan(&problem_m, &opts)?;
    let eo = eval_options(a.samples, a.quick);
    let t = Instant::now();
    let reach = evaluate(&cold, &robots, procedure, &eval, &eo, 0, &|| {});
    let all = t.elapsed().as_secs_f64();
    let slowest = reach.iter().map(|r| r.seconds).fold(0.0, f64::max);
    let starts: u64 = reach.iter().map(|r| r.ik_attempts).sum();
    let cm = a.port_move * 100.0;
    Ok(vec![
        Row {
            what: "cold every-port plan".into(),
            value: cold.seconds,
            unit: "s",
        },
        Row {
            what: format!(
                "warm re-plan, port 1 moved {cm:.0} cm ({})",
                if warm.warm_start {
                    "warm"
                } else {
                    "fell back to cold"
                }
            ),
            value: warm.seconds,
            unit: "s",
        },
        Row {
            what: format!("cold plan of the moved goal, for comparison ({cm:.0} cm)"),
            value: cold_m.seconds,
            unit: "s",
        },
        Row {
            what: format!("IK evaluation, slowest port, {} targets", a.samples),
            value: slowest,
            unit: "s",
        },
        Row {
            what: format!("IK evaluation, all {} ports", reach.len()),
            value: all,
            unit: "s",
        },
        Row {
            what: "IK starts per second in the evaluation (all cores)".into(),
            value: starts as f64 / all.max(1e-9),
            unit: "/s",
        },
    ])
}

/// One IK solve of a reachable pose (FK of a random configuration) from a random start, one
/// thread.
fn ik_rows(model: &RobotModel) -> Vec<Row> {
    let chain = &model.arm(Side::Left).chain;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let mut fk = ArmScratch::new(chain);
    let mut scratch = IkScratch::new(chain);
    let n = 2000;
    let poses: Vec<_> = (0..n)
        .map(|_| {
            let q = chain.random_configuration(&mut rng);
            fk_all(chain, &mut fk, &q).to_iso()
        })
        .collect();
    let opts = IkOptions {
        max_attempts: 16,
        position_tolerance: 1e-3,
        angle_tolerance: 1f64.to_radians(),
        ..IkOptions::default()
    };
    let (mut solved, mut starts) = (0usize, 0usize);
    let t = Instant::now();
    for p in &poses {
        let out = ik(
            chain,
            &mut scratch,
            &IkTarget::Pose(*p),
            &opts,
            &[],
            &mut |_| true,
        );
        solved += !out.solutions.is_empty() as usize;
        starts += out.attempts;
    }
    let s = t.elapsed().as_secs_f64();
    vec![
        Row {
            what: format!("IK solve of a reachable pose, one thread ({solved} of {n} solved)"),
            value: s / n as f64 * 1e6,
            unit: "µs",
        },
        Row {
            what: "IK starts per second, one thread".into(),
            value: starts as f64 / s.max(1e-9),
            unit: "/s",
        },
    ]
}

/// Map build rate (a short build at the run's grid) and single-pose queries of the loaded map.
fn map_rows(a: &BenchArgs, model: &RobotModel) -> Result<Vec<Row>> {
    let settings = MapSettings::new(a.quick);
    let opts = BuildOptions {
        grid: settings.grid,
        samples: Some(a.build_samples),
        frontier: None,
        ..BuildOptions::default()
    };
    let (_, report) = build(&model.robot, Side::Left, &opts, &|_| {})?;
    let query_ns = super::capmap::time_queries(
        &model.arm(Side::Left).map,
        &model.robot,
        Side::Left,
        1_000_000,
    );
    Ok(vec![
        Row {
            what: format!(
                "map build, uniform sampler, {} configurations",
                report.samples
            ),
            value: report.samples_per_second / 1e6,
            unit: "M configurations/s",
        },
        Row {
            what: "map query, one pose".into(),
            value: query_ns,
            unit: "ns",
        },
    ])
}
