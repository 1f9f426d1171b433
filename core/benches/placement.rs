//! Placement benchmarks (figures in BENCHMARKS.md, section "Placement"):
//! 1. one humanoid pair, one procedure, Optimize Base+Mount from loaded maps (wall clock, median of 3);
//! 2. the efficient vote against the plain triple loop over (i, j, k), per tool-base target (the
//!    plain loop is timed on a few targets and the ratio reported per target).
//!
//! Maps come from the cache (`trocar reproduce` or `trocar capmap build` fill it); missing maps are
//! built at the reproduce settings first (minutes). `TROCAR_BENCH_QUICK=1` uses the quick maps.
//! Under `cargo test --all-targets` (no `--bench` argument) it is a smoke test: quick maps, one run.
//!
//! Run: `cargo bench -p trocar-core --bench placement`.

use std::sync::Arc;
use std::time::Instant;
use trocar::capmap::cache::{cache_dir, load_or_build};
use trocar::capmap::{BuildOptions, GridParams};
use trocar::placement::base_grid::{BaseGrid, BaseGridOptions};
use trocar::placement::method::{plan, Method, PlanOptions, Problem};
use trocar::placement::mount::{MountOptions, MountSet};
use trocar::placement::targets::{ConeTargets, TargetGenerator, OPTIMIZATION_SALT};
use trocar::placement::vote::{vote, vote_plain, vote_with, voters, VoteInput, Weighting};
use trocar::placement::RobotModel;
use trocar::robot::{resolve_robot, Robot, Side};
use trocar::task::base_region::BaseRegion;
use trocar::task::procedure::Procedure;

fn model(name: &str, quick: bool) -> (Arc<RobotModel>, f64) {
    let robot = Arc::new(Robot::load(&resolve_robot(name).unwrap()).unwrap());
    let (grid, samples) = if quick {
        (
            GridParams {
                voxel: 0.05,
                directions: 50,
                rolls: 8,
            },
            1 << 23,
        )
    } else {
        (GridParams::default(), 1 << 28)
    };
    let opts = BuildOptions {
        grid,
        samples: Some(samples),
        ..BuildOptions::default()
    };
    let t = Instant::now();
    let (map, _) = load_or_build(&cache_dir(), &robot, Side::Left, &opts, &|_| {}).unwrap();
    let load = t.elapsed().as_secs_f64();
    (
        Arc::new(RobotModel::new(robot, Arc::new(map)).unwrap()),
        load,
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let test_mode = !std::env::args().any(|a| a == "--bench");
    let quick = test_mode || std::env::var_os("TROCAR_BENCH_QUICK").is_some();
    let reps = if test_mode { 1 } else { 3 };
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let opts = PlanOptions::default();
    let opt = ConeTargets::default()
        .generate(&p, opts.optimization_samples, OPTIMIZATION_SALT)
        .unwrap();
    println!(
        "threads {}, maps {}",
        rayon::current_num_threads(),
        if quick { "quick" } else { "reproduce" }
    );
    if test_mode {
        println!("test mode (no --bench): quick maps, one run; timings are not benchmarks");
    }
    for name in ["g1", "h1_2", "h1"] {
        let (m, load) = model(name, quick);
        let problem = Problem::new(&p, vec![&m, &m], &opt).unwrap();
        for method in [Method::Base, Method::BaseMount, Method::Exact] {
            let o = PlanOptions {
                method,
                ..opts.clone()
            };
            let times: Vec<f64> = (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    let r = plan(&problem, &o).unwrap();
                    assert!(r.feasible() || name == "h1");
                    t.elapsed().as_secs_f64()
                })
                .collect();
            println!(
                "plan {name},{name} cholecystectomy {}: median {:.2} s of {reps} (map load {load:.2} s)",
                method.name(),
                median(times)
            );
        }
    }
    // Vote ratio on G1's port 1 (right arm, mirrored map), full mount set.
    let (m, _) = model("g1", quick);
    let arm = m.arm(Side::Right);
    let port = opt.port(1).unwrap();
    let (poses, weights) = voters(port, Weighting::Targets, opts.vote_candidates);
    let region = BaseRegion::for_robot(&p, opt.h0, &m.robot.config).unwrap();
    let window = trocar::task::base_region::Rect2 {
        min: nalgebra::Vector2::new(-1.6, -1.8),
        max: nalgebra::Vector2::new(1.6, 1.8),
    };
    let grid = BaseGrid::for_robot(
        &region,
        window,
        &p,
        &m.robot.config,
        &BaseGridOptions::default(),
    )
    .unwrap();
    let mounts = MountSet::new(&MountOptions::default(), [0.0; 3]).unwrap();
    let n = 64.min(poses.len());
    let input = |k: usize| VoteInput {
        arm,
        world_from_t0: &poses[..k],
        weights: &weights[..k],
        h0: opt.h0,
        mounts: &mounts,
        grid: &grid,
    };
    let t = Instant::now();
    let exact = vote(&input(n));
    let t_exact = t.elapsed().as_secs_f64() / n as f64;
    let pooled_table = arm.runs(2);
    let t = Instant::now();
    let _ = vote_with(&input(n), &pooled_table);
    let t_pooled = t.elapsed().as_secs_f64() / n as f64;
    let k = 2;
    let t = Instant::now();
    let plain = vote_plain(&input(k));
    let t_plain = t.elapsed().as_secs_f64() / k as f64;
    let small = vote(&input(k));
    assert_eq!(plain, small, "plain and efficient H differ");
    println!(
        "votes per tool-base target (G1 port 1, {} mounts, {} yaws, {} base bins, {} inverse-map entries): plain triple loop {:.3} s, efficient {:.2} ms (ratio {:.0}), pooled ×2 {:.2} ms (ratio {:.0}); total votes {}",
        mounts.len(),
        grid.n_yaw(),
        grid.len(),
        arm.map.reachable_bin_count(),
        t_plain,
        t_exact * 1e3,
        t_plain / t_exact,
        t_pooled * 1e3,
        t_plain / t_pooled,
        exact.total()
    );
}
