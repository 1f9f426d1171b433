//! Capability-map benchmarks: sampling throughput (configurations per second through FK,
//! self-collision and binning, all threads), single-pose query, map load (mmap + integrity checks).
//!
//! `cargo bench -p trocar-core --bench capmap` measures at the reference grid (2 cm × 100 × 12) on
//! G1's and H1-2's left arms; under `cargo test --all-targets` (no `--bench` argument) criterion runs
//! each benchmark once and the maps are tiny. Figures go in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use std::time::Duration;
use trocar::capmap::file::{self, Expect};
use trocar::capmap::{build, BuildOptions, CapabilityMap, GridParams};
use trocar::robot::{resolve_robot, Robot, Side};

/// Whether criterion measures (`cargo bench`) rather than smoke-tests (`cargo test`).
fn measuring() -> bool {
    std::env::args().any(|a| a == "--bench")
}

fn grid() -> GridParams {
    if measuring() {
        GridParams::default()
    } else {
        GridParams {
            voxel: 0.1,
            directions: 12,
            rolls: 4,
        }
    }
}

/// Uniform samples only (no completion phase): what the sampling rate is about.
fn opts(samples: u64) -> BuildOptions {
    BuildOptions {
        grid: grid(),
        samples: Some(samples),
        first_checkpoint: samples,
        frontier: None,
        ..BuildOptions::default()
    }
}

fn robots() -> Vec<(&'static str, Robot)> {
    ["g1", "h1_2"]
        .into_iter()
        .filter_map(|n| Some((n, Robot::load(&resolve_robot(n).ok()?).ok()?)))
        .collect()
}

fn random_poses(robot: &Robot, n: usize) -> Vec<Isometry3<f64>> {
    let arm = robot.arm(Side::Left);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let (s, r) = (arm.shoulder(), arm.reach_bound());
    (0..n)
        .map(|_| {
            let p = s + Vector3::new(
                rng.random_range(-r..r),
                rng.random_range(-r..r),
                rng.random_range(-r..r),
            );
            let w = Vector3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            Isometry3::new(p, w)
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let samples: u64 = if measuring() { 1 << 23 } else { 1 << 12 };
    for (name, robot) in robots() {
        let mut g = c.benchmark_group(format!("capmap/{name}"));
        g.sample_size(10);
        // Sampling: the build's own sampling clock (allocation and compaction excluded).
        g.throughput(Throughput::Elements(samples));
        g.bench_function("sample", |b| {
            b.iter_custom(|iters| {
                let mut t = Duration::ZERO;
                for _ in 0..iters {
                    let (_, r) = build(&robot, Side::Left, &opts(samples), &|_| {}).unwrap();
                    t += Duration::from_secs_f64(r.sampling_seconds);
                }
                t
            });
        });
        let (map, _) = build(&robot, Side::Left, &opts(samples), &|_| {}).unwrap();
        let poses = random_poses(&robot, 4096);
        g.throughput(Throughput::Elements(1));
        let mut i = 0usize;
        g.bench_function("query", |b| {
            b.iter(|| {
                i = (i + 1) & 4095;
                black_box(map.lookup(black_box(&poses[i])).count)
            });
        });
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bench.capmap");
        file::save(&map, &path).unwrap();
        let want = Expect {
            robot: robot.name(),
            model_hash: &robot.model_hash,
            arm: Side::Left,
            grid: Some(grid()),
        };
        g.bench_function("load", |b| {
            b.iter(|| {
                let m: CapabilityMap = file::load_expecting(&path, &want).unwrap();
                black_box(m.reachable_bin_count())
            });
        });
        g.finish();
    }
}

criterion_group!(capmap, benches);
criterion_main!(capmap);
