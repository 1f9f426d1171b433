//! Building a capability map by sampling joint configurations (reference Sec. III-B).
//!
//! Each sampled configuration within the joint limits goes through FK, the self-collision check
//! and D; a collision-free one increments its bin's and its voxel's count and may become the
//! voxel's representative configuration (the one nearest the voxel centre, per approach face).
//!
//! | file | what |
//! |---|---|
//! | `options` | [`BuildOptions`], [`Frontier`], [`Sampler`], the settings key |
//! | `context` | the workers' shared context: draws, pass layout, neighbour tables |
//! | `sample` | the uniform samplers (stratified, random) |
//! | `complete` | the completion phase around newly reached bins |
//! | `accumulate` | per-thread counts, representatives and their merge |
//! | `stages` | stages, checkpoints and the convergence rule |
//! | `compact` | the map's header and sections from the merged counts |
//!
//! Samplers:
//! - [`Sampler::Stratified`] (default): passes of a full-factorial joint grid (points per joint in
//!   proportion to its range), each pass shifted by a random offset per joint (a randomized
//!   lattice: unbiased, evenly spread). The grid is walked depth-first, so a sample costs one joint
//!   transform (sin/cos tabulated per pass) and the collision pairs of the last link, and a
//!   collision found at joint `l` rejects the whole subtree of the joints above `l` at once.
//! - [`Sampler::Random`]: independent uniform samples, full FK and collision check each.
//!
//! Parallel on rayon's threads, deterministic for a seed: work units (a pass's value of the first
//! joint, a chunk of random samples, or a chunk of frontier seeds) draw their numbers from the
//! seed and their own index, and every merge (saturating count sums, representative = minimum
//! of a key that depends only on the sample, a new bin's seed = its sample of least key, seeds
//! queued in an order that depends only on the bin) is order-independent.
//!
//! Completion ([`Frontier`], on by default): uniform sampling finds the bulk of the reachable bins
//! quickly, but bins whose preimage in joint space is tiny (workspace boundary, orientations
//! reached only near joint limits, bins a 4-DoF arm's 4-D pose set only clips) are found at a rate
//! that falls off slowly with the sample count. So after each uniform stage (from `Frontier::after`
//! samples on) the build completes the map around what it found: every bin first reached in a round
//! gives a seed (its sample of least key); for each seed, every neighbour bin (the six
//! face-adjacent voxels; the nearest lattice directions at the seed bin's roll — its centre's, as
//! seen about each, tabled; the two adjacent rolls; with [`Frontier::diagonal_rolls`] also the
//! rolls beside the tabled one at each direction) that is not reached gets damped least-squares
//! steps from the seed's configuration into the neighbour bin's exact shape (`boxik`: voxel,
//! direction cell by its planes, roll interval; a few steps, each only while the last halved
//! the residual; joints clamped at their limits, or with [`Frontier::hold_limits`] held there
//! while the others are re-solved). Each iterate is a configuration: FK, self-collision and D
//! like a uniform sample, recorded when it lands collision-free in an unreached bin, and seeding
//! the next round. Rounds run until no new bin turns up (a flood fill of bin space through joint
//! space); an unreached bin gets a bounded number of attempts per stage (`MAX_TRIES`, from
//! different seeds). Completion configurations are not uniform, so they mark their bin and voxel
//! reached (count at least 1) without adding to the counts, which stay counts of uniform samples.
//!
//! Mirrored draws ([`BuildOptions::mirrored_draws`], for checking the mirror): the right arm is
//! sampled at the mirror images of the left arm's draws, and its completion takes seeds and
//! neighbour bins in their mirror images' order, so that it follows the left arm's build step for
//! step and the two maps differ by the model's asymmetry and floating point only.
//!
//! Convergence: the reachable-bin count is taken at checkpoints that (at least) double the total
//! count of configurations evaluated (uniform samples and completion iterates alike: each stage
//! draws as many new uniform samples as all configurations so far, then completes around their
//! new bins); the build stops when a doubling grew it by less than `growth_threshold`.
//! An explicit sample count is a count of uniform samples (the completion adds to it).

mod accumulate;
mod compact;
mod complete;
mod context;
mod options;
mod sample;
mod stages;

pub use options::{BuildOptions, Frontier, Sampler, BUILD_REVISION};

use super::grid::Grid;
use super::huge::HugeArray;
use super::map::{CapabilityMap, ConvergencePoint, REP_FACES};
use super::CapmapError;
use crate::kinematics::{ArmChain, SelfCollision};
use crate::linalg::MAX_DOF;
use crate::robot::{Robot, Side};
use accumulate::Acc;
use context::{Ctx, Draw, Parts};
use serde::Serialize;
use stages::Sampled;
use std::sync::atomic::{AtomicU64, AtomicU8};
use std::time::Instant;

/// Progress of a build, reported from worker threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuildEvent {
    /// A stage (up to the next checkpoint) starts: samples so far and at its end.
    Stage {
        /// Samples before the stage.
        from: u64,
        /// Samples at its end.
        to: u64,
    },
    /// Samples done so far.
    Progress {
        /// Configurations evaluated so far.
        samples: u64,
    },
    /// A checkpoint: the convergence curve's new point and its growth over the previous one.
    Checkpoint {
        /// The new point.
        point: ConvergencePoint,
        /// Its relative growth in reachable bins (None at the first checkpoint).
        growth: Option<f64>,
    },
    /// Sampling is done; the map is being compacted.
    Compacting,
}

/// What a build did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BuildReport {
    /// Configurations evaluated (uniform samples and completion iterates).
    pub samples: u64,
    /// Of `samples`: those free of self-collision.
    pub collision_free: u64,
    /// Collision-free samples whose pose fell outside the grid box (must be 0).
    pub outside_box: u64,
    /// Wall time of the sampling.
    pub sampling_seconds: f64,
    /// Wall time of the whole build.
    pub total_seconds: f64,
    /// `samples` over `sampling_seconds`.
    pub samples_per_second: f64,
    /// Worker threads.
    pub threads: usize,
    /// Whether the convergence rule stopped the build.
    pub converged: bool,
    /// The reachable-bin count at each checkpoint.
    pub convergence: Vec<ConvergencePoint>,
    /// Reachable bins of the map.
    pub reachable_bins: u64,
    /// Voxels with at least one reachable bin.
    pub reachable_voxels: u64,
    /// Size of the map's sections.
    pub payload_bytes: u64,
    /// Samples at which the completion phase started (None: it did not run).
    pub frontier_from: Option<u64>,
    /// Of `samples`: configurations of the completion phase's IK steps, and uniform samples.
    pub frontier_samples: u64,
    /// Of `samples`: uniform samples.
    pub uniform_samples: u64,
    /// Seeds (configurations of newly reached bins) the completion phase started from.
    pub frontier_seeds: u64,
}

/// Attempts of the completion phase per unreached bin and stage.
const MAX_TRIES: u8 = 32;

/// Build the capability map of `side` of `robot`. `progress` is called from worker threads.
///
/// ```
/// use trocar::capmap::{build, BuildOptions, GridParams};
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # let Ok(path) = resolve_robot("h1") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let opts = BuildOptions { grid: GridParams { voxel: 0.1, directions: 12, rolls: 4 }, samples: Some(100_000), ..Default::default() };
/// let (map, report) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
/// assert!(report.samples >= 100_000 && report.outside_box == 0);
/// assert_eq!(map.reachable_bin_count(), report.reachable_bins);
/// ```
pub fn build(
    robot: &Robot,
    side: Side,
    opts: &BuildOptions,
    progress: &(dyn Fn(BuildEvent) + Sync),
) -> Result<(CapabilityMap, BuildReport), CapmapError> {
    let t0 = Instant::now();
    opts.check()?;
    let arm = robot.arm(side);
    if arm.dof() > MAX_DOF {
        return Err(CapmapError::BadOptions(format!(
            "arms of more than {MAX_DOF} joints are not supported"
        )));
    }
    let coll = SelfCollision::new(robot, side);
    let grid = Grid::for_arm(opts.grid, arm)?;
    let draw = Draw::new(robot, side, opts.mirrored_draws)?;
    if opts.mirrored_draws {
        context::check_mirror_keys(&grid)?;
    }
    let threads = rayon::current_num_threads().max(1);
    check_memory(&grid, arm, opts, threads)?;
    let with_frontier = opts.frontier.is_some() as usize;
    let reached: HugeArray<AtomicU64> =
        HugeArray::zeroed(with_frontier * grid.bin_count().div_ceil(64) as usize);
    let tries: HugeArray<AtomicU8> = HugeArray::zeroed(with_frontier * grid.bin_count() as usize);
    let parts = Parts {
        arm,
        draw,
        coll: &coll,
        grid: &grid,
        reached: &reached,
        tries: &tries,
    };
    let ctx = Ctx::new(parts, opts);
    let mut accs: Vec<Acc> = (0..threads).map(|_| Acc::new(&ctx)).collect();
    let sampled = stages::sample(&ctx, &mut accs, opts, progress, t0);
    let sampling_seconds = t0.elapsed().as_secs_f64();
    progress(BuildEvent::Compacting);
    let mut acc = accs.swap_remove(0);
    for o in &accs {
        acc.merge(o);
    }
    drop(accs);
    if acc.free == 0 {
        return Err(CapmapError::BadOptions(format!(
            "no collision-free configuration among {} samples",
            acc.samples
        )));
    }
    let meta = compact::map_meta(robot, side, opts, &grid, &acc, &sampled);
    let map = compact::compact(meta, &grid, &acc, t0);
    let report = report(&map, &acc, sampled, sampling_seconds, threads);
    Ok((map, report))
}

/// Refuse a grid whose `threads` accumulators would need more than `opts.max_memory` bytes.
fn check_memory(
    grid: &Grid,
    arm: &ArmChain,
    opts: &BuildOptions,
    threads: usize,
) -> Result<(), CapmapError> {
    let bytes = grid.bin_count()
        + grid.bin_count() / 8 * opts.frontier.is_some() as u64
        + grid.voxel_count() as u64 * (4 + REP_FACES as u64 * (8 + 2 * arm.dof() as u64));
    if bytes * threads as u64 > opts.max_memory {
        return Err(CapmapError::BadOptions(format!(
            "the grid has {} bins: {threads} accumulators need {:.1} GiB (limit {:.1} GiB); use coarser --voxel/--directions/--rolls",
            grid.bin_count(),
            (bytes * threads as u64) as f64 / (1u64 << 30) as f64,
            opts.max_memory as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

/// The report of a build that made `map` from the merged accumulator `acc`.
fn report(
    map: &CapabilityMap,
    acc: &Acc,
    sampled: Sampled,
    sampling_seconds: f64,
    threads: usize,
) -> BuildReport {
    let m = map.meta();
    BuildReport {
        samples: acc.samples,
        collision_free: acc.free,
        outside_box: acc.outside,
        sampling_seconds,
        total_seconds: m.build_seconds,
        samples_per_second: acc.samples as f64 / sampling_seconds.max(1e-9),
        threads,
        converged: sampled.converged,
        convergence: sampled.curve,
        reachable_bins: m.reachable_bins,
        reachable_voxels: m.reachable_voxels,
        payload_bytes: map.payload_len() as u64,
        frontier_from: sampled.frontier_from,
        frontier_samples: sampled.completion.samples,
        uniform_samples: sampled.uniform_samples,
        frontier_seeds: sampled.completion.seeds,
    }
}
