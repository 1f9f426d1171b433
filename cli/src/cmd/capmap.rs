//! `trocar capmap build|info|query|plot|bench`: capability maps (see `trocar::capmap`).

mod plot;

use crate::util::{at_most, load_robot, parse_list, print_json};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use trocar::capmap::cache::{
    self, cache_dir, cache_path, load_or_build, CacheOutcome, EntryStatus,
};
use trocar::capmap::file::{self, Expect};
use trocar::capmap::{
    build, validate, BuildEvent, BuildOptions, CapabilityMap, Frontier, GridParams, MirroredMap,
    Sampler,
};
use trocar::geometry::pose_from_xyz_quat;
use trocar::robot::{resolve_robot, Robot, Side};

/// Most configurations a build samples (`--samples`, `--frontier-after`).
const MAX_SAMPLES: u64 = 1 << 34;
/// Most poses of the bench's recall check, bins of its precision check, and timed queries.
const MAX_RECALL: u64 = 100_000_000;
const MAX_PRECISION: u64 = 1_000_000;
const MAX_QUERIES: u64 = 1_000_000_000;

#[derive(Subcommand)]
pub enum CapmapCmd {
    /// Build an arm's capability map (to convergence unless --samples) and store it.
    Build(BuildArgs),
    /// Header, counts and convergence curve of a map file.
    Info(InfoArgs),
    /// Agreement of two map files of one robot and grid (of different arms: through the mirror).
    Compare(CompareArgs),
    /// Is an end-effector pose reachable? (right arm through the mirrored left map)
    Query(QueryArgs),
    /// PNG pictures of a map (voxel slices, directional and roll reachability).
    Plot(PlotArgs),
    /// Full-scale figures: build rate and time, file size, load and query time, recall, precision.
    Bench(BenchArgs),
    /// The maps cache: every file, whether this trocar still uses it, and (--prune) removing the
    /// stale ones.
    Cache(CacheArgs),
}

#[derive(Args)]
pub struct CacheArgs {
    /// Remove the stale files: unreadable (corrupt, truncated, an older format), built by an
    /// older build revision, or left by an interrupted save. Current and unknown files (maps of
    /// another model of their robot, of a newer trocar, ...) are kept.
    #[arg(long)]
    prune: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
pub struct GridArgs {
    /// Voxel edge (m).
    #[arg(long, default_value_t = GridParams::default().voxel)]
    voxel: f64,
    /// Approach directions.
    #[arg(long, default_value_t = GridParams::default().directions)]
    directions: u32,
    /// Roll bins.
    #[arg(long, default_value_t = GridParams::default().rolls)]
    rolls: u32,
}

impl GridArgs {
    fn params(&self) -> GridParams {
        GridParams {
            voxel: self.voxel,
            directions: self.directions,
            rolls: self.rolls,
        }
    }
}

#[derive(Args)]
pub struct BuildArgs {
    /// Robot name (robots/<name>) or path to a robot.yaml.
    #[arg(long)]
    robot: String,
    #[arg(long, default_value = "left")]
    arm: String,
    /// Sample exactly this many configurations (default: until doubling adds < 1 % bins; at
    /// most 2³⁴).
    #[arg(long)]
    samples: Option<u64>,
    /// Output file (default: the cache, where `query` and `plot` find it).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    grid: GridArgs,
    /// stratified or random.
    #[arg(long, default_value = "stratified")]
    sampler: String,
    #[arg(long, default_value_t = BuildOptions::default().seed)]
    seed: u64,
    /// Convergence threshold: stop when a doubling adds less than this fraction of bins.
    #[arg(long, default_value_t = 0.01)]
    growth: f64,
    #[command(flatten)]
    frontier: FrontierArgs,
    /// Draw the other arm's configurations and reflect them into this arm (with the same seed,
    /// the mirror images of the other arm's build's samples: for checking the mirror).
    #[arg(long)]
    mirrored_draws: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
pub struct FrontierArgs {
    /// Uniform samples before the completion phase (IK steps into unreached bins next to reached
    /// ones; at most 2³⁴).
    #[arg(long, default_value_t = Frontier::default().after)]
    frontier_after: u64,
    /// Uniform sampling only (no completion phase).
    #[arg(long)]
    no_frontier: bool,
    /// Completion also tries the rolls beside the matching roll at each neighbour direction
    /// (a few more bins for a much longer completion; see BENCHMARKS.md).
    #[arg(long)]
    diagonal_rolls: bool,
    /// Completion steps hold joints at their limits and re-solve for the others instead of
    /// clamping (more bins for a longer build; see BENCHMARKS.md).
    #[arg(long)]
    hold_limits: bool,
}

impl FrontierArgs {
    fn frontier(&self) -> Result<Option<Frontier>> {
        at_most("--frontier-after", self.frontier_after, MAX_SAMPLES)?;
        Ok((!self.no_frontier).then(|| Frontier {
            after: self.frontier_after,
            diagonal_rolls: self.diagonal_rolls,
            hold_limits: self.hold_limits,
            ..Frontier::default()
        }))
    }
}

#[derive(Args)]
pub struct InfoArgs {
    /// A capability-map file.
    file: PathBuf,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct CompareArgs {
    /// Two capability-map files.
    first: PathBuf,
    second: PathBuf,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct QueryArgs {
    #[arg(long)]
    robot: String,
    #[arg(long, default_value = "left")]
    arm: String,
    /// End-effector pose in the base frame: x,y,z,qx,qy,qz,qw.
    #[arg(long, allow_hyphen_values = true)]
    pose: String,
    /// Use this map file (of either arm) instead of the cached left map.
    #[arg(long)]
    map: Option<PathBuf>,
    #[command(flatten)]
    grid: GridArgs,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct PlotArgs {
    #[arg(long)]
    robot: String,
    #[arg(long, default_value = "left")]
    arm: String,
    /// Output directory for the PNG files.
    #[arg(long)]
    out: PathBuf,
    /// Use this map file instead of the cached one.
    #[arg(long)]
    map: Option<PathBuf>,
    #[command(flatten)]
    grid: GridArgs,
}

#[derive(Args)]
pub struct BenchArgs {
    /// Robots to measure (comma-separated).
    #[arg(long, default_value = "g1,h1,h1_2")]
    robot: String,
    #[arg(long, default_value = "left")]
    arm: String,
    #[command(flatten)]
    grid: GridArgs,
    /// Poses for the recall check (at most 10⁸).
    #[arg(long, default_value_t = 100_000)]
    recall: u64,
    /// Bins for the IK precision check (at most 10⁶).
    #[arg(long, default_value_t = 1000)]
    precision: u64,
    /// Random single-pose queries timed (at most 10⁹).
    #[arg(long, default_value_t = 1_000_000)]
    queries: u64,
    /// Sample this many configurations instead of building to convergence (at most 2³⁴).
    #[arg(long)]
    samples: Option<u64>,
    #[command(flatten)]
    frontier: FrontierArgs,
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: CapmapCmd) -> Result<()> {
    match cmd {
        CapmapCmd::Build(a) => build_cmd(a),
        CapmapCmd::Info(a) => info_cmd(a),
        CapmapCmd::Compare(a) => compare_cmd(a),
        CapmapCmd::Query(a) => query_cmd(a),
        CapmapCmd::Plot(a) => plot_cmd(a),
        CapmapCmd::Bench(a) => bench_cmd(a),
        CapmapCmd::Cache(a) => cache_cmd(a),
    }
}

/// A progress bar on stderr (drawn only on a terminal) driven by build events.
fn progress_bar() -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} samples ({per_sec}, ETA {eta}) {msg}",
        )
        .expect("valid template"),
    );
    pb
}

fn on_event(pb: &ProgressBar, quiet: bool) -> impl Fn(BuildEvent) + Sync + '_ {
    move |e| match e {
        BuildEvent::Stage { from, to } => {
            pb.set_length(to);
            pb.set_position(from);
        }
        BuildEvent::Progress { samples } => pb.set_position(samples),
        BuildEvent::Checkpoint { point, growth } => {
            let g = growth.map_or("".to_string(), |g| format!(" (+{:.2} %)", g * 100.0));
            pb.set_message(format!("{} bins{g}", point.reachable_bins));
            if !quiet {
                let line = format!(
                    "  {:>12} uniform {:>12} total samples {:>11} reachable bins{g:<12} {:>8} voxels {:7.1} s",
                    point.uniform_samples,
                    point.samples,
                    point.reachable_bins,
                    point.reachable_voxels,
                    point.seconds
                );
                // Printed above the bar on a terminal; plain lines otherwise (logs, CI).
                if pb.is_hidden() {
                    eprintln!("{line}");
                } else {
                    pb.println(line);
                }
            }
        }
        BuildEvent::Compacting => pb.set_message("compacting"),
    }
}

fn options(
    grid: GridParams,
    samples: Option<u64>,
    sampler: &str,
    seed: u64,
    growth: f64,
    frontier: Option<Frontier>,
) -> Result<BuildOptions> {
    at_most("--samples", samples.unwrap_or(0), MAX_SAMPLES)?;
    Ok(BuildOptions {
        grid,
        sampler: sampler.parse::<Sampler>()?,
        seed,
        samples,
        growth_threshold: growth,
        frontier,
        ..BuildOptions::default()
    })
}

fn build_cmd(a: BuildArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let side: Side = a.arm.parse()?;
    let opts = options(
        a.grid.params(),
        a.samples,
        &a.sampler,
        a.seed,
        a.growth,
        a.frontier.frontier()?,
    )?;
    let opts = BuildOptions {
        mirrored_draws: a.mirrored_draws,
        ..opts
    };
    // Refuse a bad grid before announcing the build.
    opts.grid.validate()?;
    let path = a
        .out
        .clone()
        .unwrap_or_else(|| cache_path(&cache_dir(), &robot, side, &opts));
    if !a.json {
        eprintln!(
            "building the {side} arm map of {} ({} DoF) at {} -> {}",
            robot.name(),
            robot.arm(side).dof(),
            opts.grid,
            path.display()
        );
    }
    let pb = progress_bar();
    let (map, report) = build(&robot, side, &opts, &on_event(&pb, a.json))?;
    pb.finish_and_clear();
    file::save(&map, &path)?;
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let stats = map.stats(Some(robot.arm(side).shoulder()));
    if a.json {
        print_json(&json!({
            "file": path,
            "file_bytes": size,
            "report": report,
            "stats": stats,
        }));
    } else {
        println!(
            "{} samples ({} collision-free) in {:.1} s = {:.2} M samples/s on {} threads; {}",
            report.samples,
            report.collision_free,
            report.sampling_seconds,
            report.samples_per_second / 1e6,
            report.threads,
            if report.converged {
                "converged"
            } else {
                "not converged (explicit sample count or cap)"
            }
        );
        if let Some(from) = report.frontier_from {
            println!(
                "completion phase from {from} samples: {} IK-step configurations from {} seeds, {} uniform samples",
                report.frontier_samples, report.frontier_seeds, report.uniform_samples
            );
        }
        println!(
            "{} reachable bins in {} voxels (mean {:.1} of {} orientations per voxel); {:.1} MiB written to {}",
            report.reachable_bins,
            report.reachable_voxels,
            stats.mean_orientations_per_voxel,
            stats.orientations_per_voxel,
            size as f64 / (1 << 20) as f64,
            path.display()
        );
    }
    Ok(())
}

fn compare_cmd(a: CompareArgs) -> Result<()> {
    let first = file::load(&a.first)?;
    let second = file::load(&a.second)?;
    let g = trocar::capmap::compare::agreement(&first, &second).with_context(|| {
        format!(
            "comparing {} with {}",
            a.first.display(),
            a.second.display()
        )
    })?;
    if a.json {
        print_json(&json!({
            "first": a.first,
            "second": a.second,
            "first_arm": first.arm(),
            "second_arm": second.arm(),
            "agreement": g,
        }));
    } else {
        println!(
            "{} ({} arm{}) and {} ({} arm): {} and {} reachable bins, {} in both: agreement {:.5}",
            a.first.display(),
            first.arm(),
            if g.mirrored { ", mirrored" } else { "" },
            a.second.display(),
            second.arm(),
            g.first,
            g.second,
            g.both,
            g.jaccard
        );
    }
    Ok(())
}

fn info_cmd(a: InfoArgs) -> Result<()> {
    let t = Instant::now();
    let map = file::load(&a.file)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    let size = std::fs::metadata(&a.file).map(|m| m.len()).unwrap_or(0);
    let stats = map.stats(None);
    let m = map.meta();
    if a.json {
        print_json(&json!({
            "file": a.file,
            "file_bytes": size,
            "format_version": file::FORMAT_VERSION,
            "load_ms": load_ms,
            "header": m,
            "stats": stats,
        }));
    } else {
        println!(
            "{}: {} {} arm, model {}",
            a.file.display(),
            m.robot,
            m.arm,
            &m.model_hash[..16.min(m.model_hash.len())]
        );
        println!(
            "  grid {}, box {:?} voxels from {:?}",
            m.grid, m.bbox.dims, m.bbox.lo
        );
        println!(
            "  {} samples ({}, seed {}), {} collision-free; {}",
            m.samples,
            m.sampler,
            m.seed,
            m.collision_free,
            if m.converged {
                "converged"
            } else {
                "not converged"
            }
        );
        println!(
            "  {} reachable bins, {} voxels, mean {:.1} orientations per voxel; {:.1} MiB",
            m.reachable_bins,
            m.reachable_voxels,
            stats.mean_orientations_per_voxel,
            size as f64 / (1 << 20) as f64
        );
        for p in &m.convergence {
            println!(
                "    {:>13} samples {:>11} bins {:>8} voxels {:7.1} s",
                p.samples, p.reachable_bins, p.reachable_voxels, p.seconds
            );
        }
    }
    Ok(())
}

/// The map for `side` (own or the other arm's to be mirrored): the given file, else the cached
/// left map (built on first use).
fn map_for(
    robot: &Robot,
    side: Side,
    map: Option<&PathBuf>,
    grid: GridParams,
) -> Result<(CapabilityMap, PathBuf)> {
    if let Some(path) = map {
        let m = file::load(path)?;
        let want = Expect {
            robot: robot.name(),
            model_hash: &robot.model_hash,
            arm: m.arm(),
            grid: None,
        };
        file::check(&m, path, &want)?;
        return Ok((m, path.clone()));
    }
    // The left map serves both arms (the right through the mirror), so it is the one cached.
    let stored = if side == Side::Right {
        Side::Left
    } else {
        side
    };
    let opts = BuildOptions {
        grid,
        ..BuildOptions::default()
    };
    let dir = cache_dir();
    let pb = progress_bar();
    let (m, outcome) = load_or_build(&dir, robot, stored, &opts, &on_event(&pb, true))?;
    pb.finish_and_clear();
    let path = match outcome {
        CacheOutcome::Loaded(p) => p,
        CacheOutcome::Built { path, refused } => {
            if let Some(e) = refused {
                eprintln!("trocar: refused the cached map ({e}); rebuilt it");
            }
            eprintln!("trocar: built and cached {}", path.display());
            path
        }
    };
    Ok((m, path))
}

fn query_cmd(a: QueryArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let side: Side = a.arm.parse()?;
    let v = parse_list(&a.pose, "--pose")?;
    let pose = pose_from_xyz_quat(&v).context("--pose")?;
    let (map, path) = map_for(&robot, side, a.map.as_ref(), a.grid.params())?;
    let (reachable, bin, count, mirrored) = if map.arm() == side {
        let l = map.lookup(&pose);
        let bin = l.bin.map(|b| {
            let c = map.bin_coords(b);
            json!({"index": map.grid().index(b), "voxel": c.voxel, "direction": c.direction, "roll": c.roll})
        });
        (l.reachable(), bin, l.count, false)
    } else {
        let l = MirroredMap::new(&map).lookup(&pose);
        let bin = l.bin.map(|c| {
            json!({
                "voxel": c.voxel, "direction": c.direction, "roll": c.roll,
                "stored_index": l.stored.bin.map(|b| map.grid().index(b)),
            })
        });
        (l.reachable(), bin, l.count(), true)
    };
    if a.json {
        print_json(&json!({
            "robot": robot.name(),
            "arm": side,
            "reachable": reachable,
            "bin": bin,
            "count": count,
            "mirrored_from": if mirrored { Some(map.arm()) } else { None },
            "map": path,
        }));
    } else {
        println!(
            "{} {side} arm: {} (bin {}, {count} configurations){}",
            robot.name(),
            if reachable {
                "reachable"
            } else {
                "unreachable"
            },
            bin.map_or("outside the map".to_string(), |b| b.to_string()),
            if mirrored {
                " via the mirrored left map"
            } else {
                ""
            }
        );
    }
    Ok(())
}

fn plot_cmd(a: PlotArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let side: Side = a.arm.parse()?;
    let (map, _) = map_for(&robot, side, a.map.as_ref(), a.grid.params())?;
    if map.arm() != side {
        bail!(
            "the map is of the {} arm; plot the {side} arm's own map (build it with --arm {side})",
            map.arm()
        );
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let files = plot::plot_all(&map, robot.name(), robot.arm(side).shoulder(), &a.out)?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}

fn bench_cmd(a: BenchArgs) -> Result<()> {
    at_most("--samples", a.samples.unwrap_or(0), MAX_SAMPLES)?;
    at_most("--recall", a.recall, MAX_RECALL)?;
    at_most("--precision", a.precision, MAX_PRECISION)?;
    at_most("--queries", a.queries, MAX_QUERIES)?;
    let frontier = a.frontier.frontier()?;
    let side: Side = a.arm.parse()?;
    let mut rows = Vec::new();
    for name in a.robot.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let robot = load_robot(name)?;
        let arm = robot.arm(side);
        let opts = BuildOptions {
            grid: a.grid.params(),
            samples: a.samples,
            frontier: frontier.clone(),
            ..BuildOptions::default()
        };
        eprintln!("{name}: building the {side} arm map at {}", opts.grid);
        let pb = progress_bar();
        let (map, report) = build(&robot, side, &opts, &on_event(&pb, a.json))?;
        pb.finish_and_clear();
        let dir = tempfile::tempdir()?;
        let path = dir.path().join(format!("{name}-{side}.capmap"));
        file::save(&map, &path)?;
        drop(map);
        let size = std::fs::metadata(&path)?.len();
        let want = Expect {
            robot: robot.name(),
            model_hash: &robot.model_hash,
            arm: side,
            grid: Some(opts.grid),
        };
        // Load time: best and median of 7 loads (integrity check included).
        let mut loads = Vec::new();
        let mut map = None;
        for _ in 0..7 {
            let t = Instant::now();
            let m = file::load_expecting(&path, &want)?;
            loads.push(t.elapsed().as_secs_f64() * 1e3);
            map = Some(m);
        }
        let map = map.expect("loaded");
        loads.sort_by(f64::total_cmp);
        let query_ns = time_queries(&map, &robot, side, a.queries);
        let recall = validate::recall(&map, &robot, side, a.recall, 0xdec0_de01);
        let mirrored_recall =
            validate::recall(&map, &robot, side.other(), a.recall / 10, 0xdec0_de02);
        let t = Instant::now();
        let precision = validate::precision(&map, &robot, a.precision, 0xdec0_de03);
        let precision_s = t.elapsed().as_secs_f64();
        let beyond = validate::beyond_reach(&map, &robot, side, 10_000, 0xdec0_de04);
        let stats = map.stats(Some(arm.shoulder()));
        let row = json!({
            "robot": name,
            "arm": side,
            "dof": arm.dof(),
            "grid": opts.grid,
            "build": report,
            "file_bytes": size,
            "load_ms_best": loads[0],
            "load_ms_median": loads[loads.len() / 2],
            "query_ns": query_ns,
            "recall": recall,
            "mirrored_recall": mirrored_recall,
            "precision": precision,
            "precision_seconds": precision_s,
            "beyond_reach": beyond,
            "stats": stats,
        });
        if !a.json {
            println!(
                "{name} {side} ({} DoF): {:.2} M samples/s, {} samples in {:.1} s ({}), {:.1} MiB, load {:.1} ms (median {:.1}), query {:.0} ns",
                arm.dof(),
                report.samples_per_second / 1e6,
                report.samples,
                report.total_seconds,
                if report.converged { "converged" } else { "not converged" },
                size as f64 / (1 << 20) as f64,
                loads[0],
                loads[loads.len() / 2],
                query_ns
            );
            println!(
                "  recall {:.4} ({} of {}), mirrored recall {:.4}, precision {:.4} ({} of {}, {:.0} s), beyond reach {} of {}",
                recall.fraction,
                recall.reachable,
                recall.poses,
                mirrored_recall.fraction,
                precision.fraction,
                precision.solved,
                precision.bins,
                precision_s,
                beyond.reachable,
                beyond.poses
            );
            println!(
                "  extent x [{:.2}, {:.2}] y [{:.2}, {:.2}] z [{:.2}, {:.2}] m, max {:.3} m from the shoulder; {} reachable voxels ({:.3} m³), {} bins, mean {:.1} / max {} orientations per voxel",
                stats.extent_min[0],
                stats.extent_max[0],
                stats.extent_min[1],
                stats.extent_max[1],
                stats.extent_min[2],
                stats.extent_max[2],
                stats.max_distance.unwrap_or(0.0),
                stats.reachable_voxels,
                stats.volume,
                stats.reachable_bins,
                stats.mean_orientations_per_voxel,
                stats.max_orientations_per_voxel
            );
        }
        rows.push(row);
    }
    if a.json {
        print_json(&json!(rows));
    }
    Ok(())
}

/// Mean time of one `lookup` (ns) over `n` random poses near the arm's workspace.
pub(crate) fn time_queries(map: &CapabilityMap, robot: &Robot, side: Side, n: u64) -> f64 {
    use rand::{Rng, SeedableRng};
    let arm = robot.arm(side);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
    let r = arm.reach_bound();
    let s = arm.shoulder();
    let poses: Vec<nalgebra::Isometry3<f64>> = (0..4096)
        .map(|_| {
            let p = s + nalgebra::Vector3::new(
                rng.random_range(-r..r),
                rng.random_range(-r..r),
                rng.random_range(-r..r),
            );
            let w = nalgebra::Vector3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            nalgebra::Isometry3::new(p, w)
        })
        .collect();
    let mut hits = 0u64;
    let t = Instant::now();
    for i in 0..n {
        hits += map.lookup(&poses[(i % 4096) as usize]).count as u64;
    }
    let ns = t.elapsed().as_nanos() as f64 / n.max(1) as f64;
    std::hint::black_box(hits);
    ns
}

fn cache_cmd(a: CacheArgs) -> Result<()> {
    let dir = cache_dir();
    let maps = cache::maps_dir(&dir);
    let robot_named = |name: &str| resolve_robot(name).ok().and_then(|p| Robot::load(&p).ok());
    let entries = cache::scan(&dir, &robot_named)?;
    let (removed, freed) = if a.prune {
        cache::prune(&entries)?
    } else {
        (Vec::new(), 0)
    };
    let count = |f: fn(&EntryStatus) -> bool| entries.iter().filter(|e| f(&e.status)).count();
    let current = count(|s| matches!(s, EntryStatus::Current));
    let stale = count(|s| matches!(s, EntryStatus::Stale(_)));
    let unknown = count(|s| matches!(s, EntryStatus::Unknown(_)));
    let bytes: u64 = entries.iter().map(|e| e.bytes).sum();
    if a.json {
        print_json(&json!({
            "dir": maps,
            "entries": entries,
            "files": entries.len(),
            "bytes": bytes,
            "current": current,
            "stale": stale,
            "unknown": unknown,
            "pruned": a.prune,
            "removed": removed,
            "freed_bytes": freed,
        }));
        return Ok(());
    }
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    println!("{}", maps.display());
    for e in &entries {
        let name = e.path.file_name().unwrap_or_default().to_string_lossy();
        let (tag, why) = match &e.status {
            EntryStatus::Current => ("current", String::new()),
            EntryStatus::Stale(r) => ("stale", format!(": {r}")),
            EntryStatus::Unknown(r) => ("unknown", format!(": {r}")),
        };
        println!("  {tag:<8} {:>8.1} MiB  {name}{why}", mib(e.bytes));
    }
    println!(
        "{} files, {:.1} MiB: {current} current, {stale} stale, {unknown} unknown",
        entries.len(),
        mib(bytes)
    );
    if a.prune {
        println!(
            "removed {} stale files ({:.1} MiB)",
            removed.len(),
            mib(freed)
        );
    } else if stale > 0 {
        println!("(--prune removes the stale files)");
    }
    Ok(())
}
