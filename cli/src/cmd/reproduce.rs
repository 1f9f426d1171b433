//! `trocar reproduce`: the reference's Table II on our models — 3 humanoids × 3 procedures × (Heuristic,
//! Optimize Base, Optimize Base+Mount, and our exact objective as a 4th row) — with IK-verified reach
//! per port; writes `report/` (table.md, comparison.md, table.json, figures/*.png).

use super::place::{
    bar, eval_options, evaluate, load_models, plan_options, sample_targets, MapSettings,
};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use trocar::placement::bound::{position_bound, BoundOptions};
use trocar::placement::method::{floor_figure, plan, Method, Problem};
use trocar::placement::plot::write_png;
use trocar::placement::report::{
    procedure_label, robot_label, CellBound, CellResult, ProcedureColumns, Report, RunInfo,
};
use trocar::placement::RobotModel;
use trocar::robot::Robot;
use trocar::task::procedure::Procedure;

#[derive(Args)]
pub struct ReproduceArgs {
    /// Fewer targets, coarse maps and a coarse search (minutes; for CI).
    #[arg(long)]
    pub quick: bool,
    /// Output directory (default: report, or report/quick with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Tool-tip targets per port for the IK-verified reach (default 10⁴, 400 with --quick; at
    /// most 10⁵).
    #[arg(long)]
    pub samples: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "g1,h1,h1_2")]
    pub robots: String,
    #[arg(
        long,
        default_value = "cholecystectomy,inguinal_hernia,sleeve_gastrectomy"
    )]
    pub procedures: String,
    #[arg(long, default_value = "heuristic,base,base-mount,exact,every-port")]
    pub methods: String,
    /// Placement options (YAML or JSON) applied to every method.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Targets per port of the position-only bound of each (robot, procedure) (0: no bound).
    #[arg(long)]
    pub bound_samples: Option<usize>,
}

/// The position-only bound of every (robot, procedure), the best over the assignments the
/// procedure leaves open (just its own in the shipped procedures): a coarser
/// grid for quick runs.
fn bounds(
    robots: &[String],
    models: &BTreeMap<String, Arc<RobotModel>>,
    procs: &[Procedure],
    samples: usize,
    quick: bool,
    seed: u64,
) -> Result<Vec<CellBound>> {
    // A budget of verified stances keeps the main job's time: where it runs out, the figure is
    // still an upper bound over the grid (marked in the report).
    let mut opts = BoundOptions {
        max_stances: 300,
        ..BoundOptions::default()
    };
    if quick {
        (opts.step, opts.yaw_step_deg, opts.height_step) = (0.06, 15.0, 0.1);
        opts.max_stances = 50;
    }
    let mut out = Vec::new();
    if samples == 0 {
        return Ok(out);
    }
    let pb = bar((robots.len() * procs.len()) as u64, "position-only bounds");
    for r in robots {
        let robot = models[r].robot.as_ref();
        for p in procs {
            let t = Instant::now();
            let (_, targets) = sample_targets(p, samples, 1, seed ^ 0xb0)?;
            let team: Vec<&Robot> = (0..p.humanoid_count()).map(|_| robot).collect();
            let b = position_bound(p, &team, &targets, &opts)?;
            let best = b.first();
            let worst_port = best.and_then(|b| {
                b.humanoids
                    .iter()
                    .flat_map(|h| h.ports.iter())
                    .min_by(|x, y| x.reach.total_cmp(&y.reach))
            });
            out.push(CellBound {
                robot: r.clone(),
                procedure: p.name.clone(),
                worst: best.map_or(0.0, |b| b.worst),
                port: worst_port.map(|w| w.port),
                proven: best.is_some_and(|b| b.humanoids.iter().all(|h| h.proven)),
                targets: samples,
                seconds: t.elapsed().as_secs_f64(),
            });
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    Ok(out)
}

fn list(s: &str) -> Vec<String> {
    s.split(',')
        .map(|x| x.trim().to_string())
        .filter(|x| !x.is_empty())
        .collect()
}

/// Why our numbers differ from the reference's (written into the report).
const EXPLANATION: &str = "\
Our table is the reference's experiment re-run on models built here, not a copy of its setup, so the numbers
are expected to differ in level while the comparisons between methods, robots and procedures are what carries over:

- **Anatomy and ports.** The reference places ports on the Human Reference Atlas skin model with surgeons'
  feedback; we use the illustrative layouts of `config/procedures/` (same port counts, 6–8 cm spacing,
  4 cm insufflation offset, table tilts within the stated ranges), with cones whose volumes match Table II
  to 0.1 % but whose axes, spans and depths were chosen by us (the paper does not give them). Which port
  is hard depends on those choices.
- **Robots.** Our G1, H1 and H1-2 are authored URDFs with fitted collision primitives (`robots/`), end
  effectors at the palm / flange / forearm end and a zero mount translation; the reference's exact frames,
  mount offsets and collision models are not published. Self-collision is checked against the body with
  the other arm at its nominal pose. A robot may stand where its body without the arms (its collision
  shapes at the standing posture, and a foot block) keeps 5 cm in 3D from the table top, the table's
  pedestal and the patient, so feet go under the top's overhang; its heading stays within 90° of the
  direction to the ports (no robot turns its back to the patient; `room.heading_tolerance_deg`).
- **Tools.** 0.45 m shafts, insertion 0.08–0.40 m, a pitch–yaw–roll wrist with ±80° joints (`config/tools/`);
  the free roll of the wristed tool about the shaft is sampled at 12 angles (× 2 wrist branches), and so is
  the 0° endoscope's (rolling it only rotates the image, which the video chain rotates back).
- **Table height.** We search the base height relative to the patient through the table's adjustable range
  (the pelvis height is fixed by the robot); the reference optimizes z within S_B without saying how.
- **Maps and search.** Our maps use the reference's grid (2 cm, 100 directions, 12 rolls) but a fixed
  sample budget (not run to convergence); votes are cast on 5 cm × 10° base bins at 4 cm height steps from
  a few hundred targets per port; humanoids share one table height and keep their footprints apart.
- **Evaluation.** 10⁴ fresh tool-tip targets per port (independent of the optimization sample), IK with
  1 mm / 1° tolerance seeded from the map, a target counting as reached when any RCM-compliant tool-base
  candidate has a self-collision-free solution. Arm–arm and arm–patient collisions are not counted
  against reach (as in the reference), but the exact and every-port methods keep the two robots' arms
  apart at representative poses when choosing the placement. The every-port method (ours) maximizes
  the worst port's IK-verified reach on the optimization sample, then the mean.
";

pub fn run(a: ReproduceArgs) -> Result<()> {
    let t = Instant::now();
    let robots = list(&a.robots);
    let procedures = list(&a.procedures);
    let methods: Vec<Method> = list(&a.methods)
        .iter()
        .map(|m| m.parse::<Method>())
        .collect::<Result<_, _>>()?;
    if robots.is_empty() || procedures.is_empty() || methods.is_empty() {
        bail!("--robots, --procedures and --methods must not be empty");
    }
    let samples = a.samples.unwrap_or(if a.quick { 400 } else { 10_000 });
    if samples == 0 {
        bail!("--samples must be positive");
    }
    crate::util::at_most("--samples", samples as u64, super::place::MAX_TARGETS)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(if a.quick { "report/quick" } else { "report" }));
    let base_opts = plan_options(None, a.quick, a.config.as_ref())?;
    let procs: Vec<Procedure> = procedures
        .iter()
        .map(|p| Procedure::load_named(p))
        .collect::<Result<_, _>>()?;
    let maps = MapSettings::new(a.quick);
    let (models, map_seconds) = load_models(&robots, maps)?;
    // Targets per procedure, shared by every robot and method.
    let pb = bar(procs.len() as u64, "sampling targets");
    let mut targets = Vec::new();
    for p in &procs {
        targets.push(sample_targets(
            p,
            samples,
            base_opts.optimization_samples,
            a.seed,
        )?);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let eo = eval_options(samples, a.quick);
    let total_ports: usize = procs.iter().map(|p| p.ports.len()).sum();
    let pb = bar(
        (robots.len() * methods.len() * (total_ports + procs.len())) as u64,
        "placements and IK reach",
    );
    let mut cells = Vec::new();
    for r in &robots {
        let model: &RobotModel = models[r].as_ref();
        for (p, (opt, eval)) in procs.iter().zip(&targets) {
            let team: Vec<&RobotModel> = (0..p.humanoid_count()).map(|_| model).collect();
            let problem = Problem::new(p, team.clone(), opt)?;
            for &m in &methods {
                pb.set_message(format!("{r} {} {}", p.name, m.name()));
                let mut o = base_opts.clone();
                o.method = m;
                let placement = plan(&problem, &o)
                    .with_context(|| format!("{r} / {} / {}", p.name, m.name()))?;
                pb.inc(1);
                let te = Instant::now();
                let reach = evaluate(&placement, &team, p, eval, &eo, a.seed, &|| pb.inc(1));
                if reach.is_empty() {
                    pb.inc(p.ports.len() as u64);
                }
                cells.push(CellResult {
                    robot: r.clone(),
                    procedure: p.name.clone(),
                    method: m,
                    placement,
                    reach,
                    evaluation_seconds: te.elapsed().as_secs_f64(),
                });
            }
        }
    }
    pb.finish_and_clear();
    let report = Report {
        run: RunInfo {
            quick: a.quick,
            samples,
            optimization_samples: base_opts.optimization_samples,
            seed: a.seed,
            grid: format!(
                "{:.0} mm × {:.0}° × {:.0} mm table steps; maps {} mm voxels × {} directions × {} rolls, {} samples",
                base_opts.grid.step * 1e3,
                base_opts.grid.yaw_step_deg,
                base_opts.grid.height_step * 1e3,
                maps.grid.voxel * 1e3,
                maps.grid.directions,
                maps.grid.rolls,
                maps.samples
            ),
            tolerance: format!(
                "{} mm, {}°",
                eo.position_tolerance * 1e3,
                eo.angle_tolerance_deg
            ),
            threads: rayon::current_num_threads(),
            map_seconds,
            total_seconds: 0.0,
        },
        robots: robots.clone(),
        procedures: procs
            .iter()
            .map(|p| ProcedureColumns {
                procedure: p.name.clone(),
                ports: p.ports.iter().map(|x| x.id).collect(),
                volumes_cm3: p.ports.iter().map(|x| x.cone.volume() * 1e6).collect(),
            })
            .collect(),
        methods: methods.clone(),
        cells,
        bounds: bounds(
            &robots,
            &models,
            &procs,
            a.bound_samples.unwrap_or(if a.quick { 30 } else { 200 }),
            a.quick,
            a.seed,
        )?,
    };
    // Figures: Base+Mount and exact placements per robot and procedure.
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let pb = bar((robots.len() * procs.len()) as u64, "figures");
    for r in &robots {
        let model: &RobotModel = models[r].as_ref();
        for (p, (opt, _)) in procs.iter().zip(&targets) {
            let team: Vec<&RobotModel> = (0..p.humanoid_count()).map(|_| model).collect();
            let problem = Problem::new(p, team, opt)?;
            for m in [Method::BaseMount, Method::Exact, Method::EveryPort] {
                let Some(cell) = report.cell(r, &p.name, m) else {
                    continue;
                };
                let title = format!(
                    "{} — {} — {}",
                    robot_label(r),
                    procedure_label(&p.name),
                    m.label()
                );
                let fig = floor_figure(&problem, &base_opts, &cell.placement, &title)?;
                let path = fig_dir.join(format!("{r}_{}_{}.png", p.name, m.name()));
                write_png(&fig, &path).map_err(anyhow::Error::msg)?;
            }
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let mut report = report;
    report.run.total_seconds = t.elapsed().as_secs_f64();
    let md = report.markdown(EXPLANATION);
    let cmp = format!(
        "# Our Table II next to the reference's\n\n{}\n## Findings\n\n{}\n## Why the numbers differ\n\n{}",
        report.comparison_markdown(),
        report.findings_markdown(),
        EXPLANATION
    );
    std::fs::write(out.join("table.md"), &md).context("writing table.md")?;
    std::fs::write(out.join("comparison.md"), cmp).context("writing comparison.md")?;
    std::fs::write(
        out.join("table.json"),
        serde_json::to_string_pretty(&report).expect("report serializes"),
    )
    .context("writing table.json")?;
    println!("{}", report.table_markdown());
    println!("{}", report.findings_markdown());
    println!(
        "wrote {} (table.md, comparison.md, table.json, figures/) in {:.0} s (maps {:.0} s)",
        out.display(),
        report.run.total_seconds,
        map_seconds
    );
    Ok(())
}
