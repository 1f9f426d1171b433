//! Building a capability map by sampling joint configurations (reference Sec. III-B).
//!
//! Each sampled configuration within the joint limits goes through FK, the self-collision check
//! and D; a collision-free one increments its bin's and its voxel's count and may become the
//! voxel's representative configuration (the one nearest the voxel centre, per approach face).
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
//! joint, or a chunk of 65 536 random samples) draw their numbers from the seed and their own
//! index, and every merge (saturating count sums, representative = minimum of a key that depends
//! only on the sample) is order-independent.
//!
//! Convergence: the reachable-bin count is taken at checkpoints that double the sample count;
//! the build stops when a doubling grew it by less than `growth_threshold` (1 %), unless an
//! explicit sample count is given.

use super::grid::Grid;
use super::map::{approach_face, quantize, CapabilityMap, ConvergencePoint, MapMeta, REP_FACES};
use super::{CapmapError, GridParams, VoxelBox};
use crate::kinematics::{
    fk_all, fk_finish, fk_joint, ArmChain, ArmScratch, CollisionScratch, Frame, SelfCollision,
};
use crate::robot::{Robot, Side};
use nalgebra::{Rotation3, UnitQuaternion};
use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// How joint configurations are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    Stratified,
    Random,
}

impl Sampler {
    pub fn name(self) -> &'static str {
        match self {
            Sampler::Stratified => "stratified",
            Sampler::Random => "random",
        }
    }
}

impl std::str::FromStr for Sampler {
    type Err = CapmapError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "stratified" => Ok(Sampler::Stratified),
            "random" => Ok(Sampler::Random),
            o => Err(CapmapError::BadOptions(format!(
                "unknown sampler '{o}' (stratified or random)"
            ))),
        }
    }
}

/// Build settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    pub grid: GridParams,
    pub sampler: Sampler,
    pub seed: u64,
    /// Sample this many configurations and stop (no convergence rule). Stratified builds round
    /// to whole passes.
    pub samples: Option<u64>,
    /// Convergence: stop when doubling the samples grew the reachable bins by less than this.
    pub growth_threshold: f64,
    /// Samples at the first checkpoint (and the size of a stratified pass).
    pub first_checkpoint: u64,
    /// Never sample more than this (the build then reports `converged: false`).
    pub max_samples: u64,
    /// Refuse builds whose per-thread accumulators would exceed this many bytes in all.
    pub max_memory: u64,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            grid: GridParams::default(),
            sampler: Sampler::Stratified,
            seed: 0x5eed_ca9a,
            samples: None,
            growth_threshold: 0.01,
            first_checkpoint: 1 << 22,
            max_samples: 1 << 34,
            max_memory: 12 << 30,
        }
    }
}

/// Progress of a build, reported from worker threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuildEvent {
    /// A stage (up to the next checkpoint) starts: samples so far and at its end.
    Stage { from: u64, to: u64 },
    /// Samples done so far.
    Progress { samples: u64 },
    /// A checkpoint: the convergence curve's new point and its growth over the previous one.
    Checkpoint {
        point: ConvergencePoint,
        growth: Option<f64>,
    },
    /// Sampling is done; the map is being compacted.
    Compacting,
}

/// What a build did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BuildReport {
    pub samples: u64,
    pub collision_free: u64,
    /// Collision-free samples whose pose fell outside the grid box (must be 0).
    pub outside_box: u64,
    pub sampling_seconds: f64,
    pub total_seconds: f64,
    pub samples_per_second: f64,
    pub threads: usize,
    pub converged: bool,
    pub convergence: Vec<ConvergencePoint>,
    pub reachable_bins: u64,
    pub reachable_voxels: u64,
    pub payload_bytes: u64,
}

const CHUNK: u64 = 1 << 16;
/// Samples counted at once (see [`Acc::flush`]).
const BATCH: usize = 64;
/// Largest arm handled.
const MAX_DOF: usize = 12;

/// A collision-free sample waiting to be counted.
#[derive(Clone, Copy)]
struct Pending {
    bin: usize,
    voxel: u32,
    slot: u32,
    key: u64,
    q: [f64; MAX_DOF],
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

#[inline]
fn unit_f64(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Immutable build context shared by the workers.
struct Ctx<'a> {
    arm: &'a ArmChain,
    coll: &'a SelfCollision,
    grid: &'a Grid,
    seed: u64,
    o: usize,
    /// Stratified: points per joint, pass size, samples per unit (first-joint value).
    n: Vec<usize>,
    pass: u64,
    subtree: Vec<u64>,
}

/// Per-thread accumulator over the build box.
struct Acc {
    counts: memmap2::MmapMut,
    /// Collision-free samples waiting to be counted (batched so their cache misses overlap).
    pending: Vec<Pending>,
    vox: Vec<u32>,
    rep_key: Vec<u64>,
    rep_q: Vec<u16>,
    samples: u64,
    free: u64,
    outside: u64,
    fk: ArmScratch,
    cs: CollisionScratch,
    q: Vec<f64>,
    sc: Vec<Vec<(f64, f64, f64)>>,
}

impl Acc {
    fn new(ctx: &Ctx) -> Acc {
        let v = ctx.grid.voxel_count();
        let dof = ctx.arm.dof();
        let mut counts = memmap2::MmapMut::map_anon((v * ctx.o).max(1))
            .expect("anonymous memory for the bin counts");
        #[cfg(target_os = "linux")]
        {
            // Huge pages: the counts are hit at random; 4 KiB pages would make every hit a TLB miss.
            let _ = counts.advise(memmap2::Advice::HugePage);
        }
        counts[0] = 0;
        Acc {
            counts,
            pending: Vec::with_capacity(BATCH),
            vox: vec![0; v],
            rep_key: vec![u64::MAX; v * REP_FACES],
            rep_q: vec![0; v * REP_FACES * dof],
            samples: 0,
            free: 0,
            outside: 0,
            fk: ArmScratch::new(ctx.arm),
            cs: CollisionScratch::default(),
            q: vec![0.0; dof],
            sc: ctx.n.iter().map(|&n| Vec::with_capacity(n)).collect(),
        }
    }

    /// Record a collision-free configuration `q` (in `self.q`) with pose `f`.
    #[inline(always)]
    fn record(&mut self, ctx: &Ctx, f: &Frame, id: u64) {
        self.free += 1;
        let Some(v) = ctx.grid.voxel_of(&f.p) else {
            self.outside += 1;
            return;
        };
        let o = ctx.grid.orientation_of(&f.r);
        let bin = v as usize * ctx.o + o as usize;
        // Representative: nearest the voxel centre (tie: a hash of the sample).
        let h = ctx.grid.params.voxel;
        let mut d2 = 0.0;
        for a in 0..3 {
            let centre = ((f.p[a] / h).floor() + 0.5) * h;
            d2 += (f.p[a] - centre) * (f.p[a] - centre);
        }
        let key = ((d2 as f32).to_bits() as u64) << 32 | (splitmix(id ^ ctx.seed) & 0xffff_ffff);
        let slot = v as usize * REP_FACES + approach_face(&f.r.column(0).into());
        #[cfg(target_arch = "x86_64")]
        // SAFETY: prefetch is a hint; the addresses are in bounds.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(self.counts.as_ptr().add(bin) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(self.rep_key.as_ptr().add(slot) as *const i8);
        }
        let mut q = [0.0; MAX_DOF];
        q[..self.q.len()].copy_from_slice(&self.q);
        self.pending.push(Pending {
            bin,
            voxel: v,
            slot: slot as u32,
            key,
            q,
        });
        if self.pending.len() == BATCH {
            self.flush(ctx);
        }
    }

    /// Count the pending samples.
    fn flush(&mut self, ctx: &Ctx) {
        for p in &self.pending {
            let c = &mut self.counts[p.bin];
            *c = c.saturating_add(1);
        }
        let dof = self.q.len();
        for p in &self.pending {
            let v = p.voxel as usize;
            self.vox[v] = self.vox[v].saturating_add(1);
            let slot = p.slot as usize;
            if p.key < self.rep_key[slot] {
                self.rep_key[slot] = p.key;
                for j in 0..dof {
                    self.rep_q[slot * dof + j] =
                        quantize(p.q[j], ctx.arm.lower[j], ctx.arm.upper[j]);
                }
            }
        }
        self.pending.clear();
    }

    fn random_unit(&mut self, ctx: &Ctx, unit: u64, end: u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(ctx.seed ^ splitmix(unit)));
        let start = unit * CHUNK;
        let stop = ((unit + 1) * CHUNK).min(end);
        let arm = ctx.arm;
        for id in start..stop {
            for j in 0..arm.dof() {
                self.q[j] = arm.lower[j] + (arm.upper[j] - arm.lower[j]) * unit_f64(&mut rng);
            }
            let f = fk_all(arm, &mut self.fk, &self.q);
            self.samples += 1;
            if ctx.coll.check(&self.fk, &mut self.cs) {
                continue;
            }
            self.record(ctx, &f, id);
        }
    }

    /// Stratified unit: pass `unit / n0`, first joint at grid value `unit % n0`.
    fn stratified_unit(&mut self, ctx: &Ctx, unit: u64) {
        let n0 = ctx.n[0] as u64;
        let (pass, i0) = (unit / n0, (unit % n0) as usize);
        let arm = ctx.arm;
        // Per-pass shift of every joint's grid, from the seed and the pass only.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(ctx.seed ^ splitmix(!pass)));
        for j in 0..arm.dof() {
            let shift = unit_f64(&mut rng);
            let n = ctx.n[j];
            let step = (arm.upper[j] - arm.lower[j]) / n as f64;
            self.sc[j].clear();
            for t in 0..n {
                let q = arm.lower[j] + (t as f64 + shift) * step;
                let (s, c) = q.sin_cos();
                self.sc[j].push((q, s, c));
            }
        }
        let id0 = pass * ctx.pass + i0 as u64 * ctx.subtree[0];
        let (q, s, c) = self.sc[0][i0];
        self.q[0] = q;
        fk_joint(arm, &mut self.fk, 0, q, s, c);
        if ctx.coll.check_level(&self.fk, &mut self.cs, 0) {
            self.samples += ctx.subtree[0];
            return;
        }
        if arm.dof() == 1 {
            self.leaf(ctx, id0);
        } else {
            self.dfs(ctx, 1, id0);
        }
    }

    fn dfs(&mut self, ctx: &Ctx, level: usize, id: u64) {
        let last = ctx.arm.dof() - 1;
        for t in 0..ctx.n[level] {
            let (q, s, c) = self.sc[level][t];
            self.q[level] = q;
            fk_joint(ctx.arm, &mut self.fk, level, q, s, c);
            let sub = id + t as u64 * ctx.subtree[level];
            if ctx.coll.check_level(&self.fk, &mut self.cs, level) {
                self.samples += ctx.subtree[level];
                continue;
            }
            if level == last {
                self.leaf(ctx, sub);
            } else {
                self.dfs(ctx, level + 1, sub);
            }
        }
    }

    #[inline(always)]
    fn leaf(&mut self, ctx: &Ctx, id: u64) {
        self.samples += 1;
        let f = fk_finish(ctx.arm, &mut self.fk);
        self.record(ctx, &f, id);
    }

    fn merge(&mut self, o: &Acc) {
        for (a, b) in self.counts.iter_mut().zip(o.counts.iter()) {
            *a = a.saturating_add(*b);
        }
        for (a, b) in self.vox.iter_mut().zip(&o.vox) {
            *a = a.saturating_add(*b);
        }
        let dof = self.q.len();
        for s in 0..self.rep_key.len() {
            let (ka, kb) = (self.rep_key[s], o.rep_key[s]);
            let qa = &self.rep_q[s * dof..(s + 1) * dof];
            let qb = &o.rep_q[s * dof..(s + 1) * dof];
            if kb < ka || (kb == ka && kb != u64::MAX && qb < qa) {
                self.rep_key[s] = kb;
                self.rep_q[s * dof..(s + 1) * dof]
                    .copy_from_slice(&o.rep_q[s * dof..(s + 1) * dof]);
            }
        }
        self.samples += o.samples;
        self.free += o.free;
        self.outside += o.outside;
    }
}

/// Non-zero bytes of `w`.
#[inline]
fn nonzero_bytes(w: u64) -> u32 {
    const L: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    let t = !(((w & L) + L) | w | L);
    8 - t.count_ones()
}

/// Reachable bins and voxels of the union of the accumulators.
fn union_counts(accs: &[Acc]) -> (u64, u64) {
    let n = accs[0].counts.len();
    let mut bins = 0u64;
    let mut i = 0;
    while i + 8 <= n {
        let mut w = 0u64;
        for a in accs {
            w |= u64::from_le_bytes(a.counts[i..i + 8].try_into().expect("8 bytes"));
        }
        bins += nonzero_bytes(w) as u64;
        i += 8;
    }
    bins += (i..n)
        .filter(|&j| accs.iter().any(|a| a.counts[j] != 0))
        .count() as u64;
    let voxels = (0..accs[0].vox.len())
        .filter(|&v| accs.iter().any(|a| a.vox[v] != 0))
        .count() as u64;
    (bins, voxels)
}

/// Points per joint of a stratified pass of about `target` samples (in proportion to the ranges).
fn stratified_counts(arm: &ArmChain, target: u64) -> Vec<usize> {
    let ranges: Vec<f64> = (0..arm.dof())
        .map(|j| (arm.upper[j] - arm.lower[j]).max(0.0))
        .collect();
    let active: Vec<f64> = ranges.iter().copied().filter(|&r| r > 1e-12).collect();
    if active.is_empty() {
        return vec![1; arm.dof()];
    }
    let prod: f64 = active.iter().product();
    let c = (target as f64 / prod).powf(1.0 / active.len() as f64);
    ranges
        .iter()
        .map(|&r| {
            if r > 1e-12 {
                ((r * c).round() as usize).max(1)
            } else {
                1
            }
        })
        .collect()
}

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
    opts.grid.validate()?;
    if !(opts.growth_threshold > 0.0 && opts.growth_threshold < 1.0) {
        return Err(CapmapError::BadOptions(format!(
            "growth threshold {} is outside (0, 1)",
            opts.growth_threshold
        )));
    }
    if opts.samples == Some(0) || opts.first_checkpoint == 0 {
        return Err(CapmapError::BadOptions(
            "the sample count must be positive".into(),
        ));
    }
    let arm = robot.arm(side);
    if arm.dof() > MAX_DOF {
        return Err(CapmapError::BadOptions(format!(
            "arms of more than {MAX_DOF} joints are not supported"
        )));
    }
    let coll = SelfCollision::new(robot, side);
    let grid = Grid::for_arm(opts.grid, arm)?;
    let threads = rayon::current_num_threads().max(1);
    let bytes = grid.bin_count()
        + grid.voxel_count() as u64 * (4 + REP_FACES as u64 * (8 + 2 * arm.dof() as u64));
    if bytes * threads as u64 > opts.max_memory {
        return Err(CapmapError::BadOptions(format!(
            "the grid has {} bins: {threads} accumulators need {:.1} GiB (limit {:.1} GiB); use coarser --voxel/--directions/--rolls",
            grid.bin_count(),
            (bytes * threads as u64) as f64 / (1u64 << 30) as f64,
            opts.max_memory as f64 / (1u64 << 30) as f64
        )));
    }
    let pass_target = opts
        .samples
        .unwrap_or(u64::MAX)
        .min(opts.first_checkpoint)
        .max(1);
    let n = match opts.sampler {
        Sampler::Stratified => stratified_counts(arm, pass_target),
        Sampler::Random => vec![1; arm.dof()],
    };
    let mut subtree = vec![1u64; arm.dof()];
    for j in (0..arm.dof().saturating_sub(1)).rev() {
        subtree[j] = subtree[j + 1] * n[j + 1] as u64;
    }
    let pass = subtree[0] * n[0] as u64;
    let ctx = Ctx {
        arm,
        coll: &coll,
        grid: &grid,
        seed: opts.seed,
        o: grid.orientations(),
        n,
        pass,
        subtree,
    };
    // Checkpoints in work units: stratified = passes, random = samples.
    let (unit_samples, first, explicit) = match opts.sampler {
        Sampler::Stratified => (pass, 1u64, opts.samples.map(|s| s.div_ceil(pass).max(1))),
        Sampler::Random => (1, opts.first_checkpoint, opts.samples),
    };
    let max_units = (opts.max_samples / unit_samples).max(first);
    let mut accs: Vec<Acc> = (0..threads).map(|_| Acc::new(&ctx)).collect();
    let done = AtomicU64::new(0);
    let mut curve: Vec<ConvergencePoint> = Vec::new();
    let mut at = 0u64; // work units done
    let mut next = match explicit {
        Some(e) => first.min(e),
        None => first,
    };
    let mut converged = false;
    loop {
        progress(BuildEvent::Stage {
            from: at * unit_samples,
            to: next * unit_samples,
        });
        // Work units of this stage: stratified = (pass, first-joint value); random = chunks.
        let (u0, u1) = match opts.sampler {
            Sampler::Stratified => (at * ctx.n[0] as u64, next * ctx.n[0] as u64),
            Sampler::Random => (at / CHUNK, next.div_ceil(CHUNK)),
        };
        let counter = AtomicU64::new(u0);
        let end_sample = next;
        rayon::scope(|s| {
            for acc in accs.iter_mut() {
                let (ctx, counter, done) = (&ctx, &counter, &done);
                s.spawn(move |_| loop {
                    let u = counter.fetch_add(1, Ordering::Relaxed);
                    if u >= u1 {
                        break;
                    }
                    let before = acc.samples;
                    match opts.sampler {
                        Sampler::Stratified => acc.stratified_unit(ctx, u),
                        Sampler::Random => acc.random_unit(ctx, u, end_sample),
                    }
                    acc.flush(ctx);
                    let total = done.fetch_add(acc.samples - before, Ordering::Relaxed)
                        + acc.samples
                        - before;
                    progress(BuildEvent::Progress { samples: total });
                });
            }
        });
        at = next;
        let (bins, voxels) = union_counts(&accs);
        let point = ConvergencePoint {
            samples: done.load(Ordering::Relaxed),
            reachable_bins: bins,
            reachable_voxels: voxels,
            seconds: t0.elapsed().as_secs_f64(),
        };
        let growth = curve
            .last()
            .map(|p| (bins as f64 - p.reachable_bins as f64) / (p.reachable_bins.max(1)) as f64);
        curve.push(point);
        progress(BuildEvent::Checkpoint { point, growth });
        match explicit {
            Some(e) => {
                if at >= e {
                    break;
                }
                next = (at * 2).min(e);
            }
            None => {
                if growth.is_some_and(|g| g < opts.growth_threshold) {
                    converged = true;
                    break;
                }
                if at >= max_units {
                    break;
                }
                next = (at * 2).min(max_units);
            }
        }
    }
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
    let meta = MapMeta {
        robot: robot.name().to_string(),
        arm: side,
        model_hash: robot.model_hash.clone(),
        grid: opts.grid,
        bbox: grid.bbox,
        dof: arm.dof(),
        joint_lower: arm.lower.clone(),
        joint_upper: arm.upper.clone(),
        sampler: opts.sampler.name().to_string(),
        seed: opts.seed,
        samples: acc.samples,
        collision_free: acc.free,
        converged,
        growth_threshold: opts.growth_threshold,
        convergence: curve.clone(),
        reachable_bins: 0,
        reachable_voxels: 0,
        build_seconds: 0.0,
        built_by: format!("trocar {}", env!("CARGO_PKG_VERSION")),
        sections: Vec::new(),
    };
    let map = compact(meta, &grid, &acc, t0);
    let m = map.meta();
    let report = BuildReport {
        samples: acc.samples,
        collision_free: acc.free,
        outside_box: acc.outside,
        sampling_seconds,
        total_seconds: m.build_seconds,
        samples_per_second: acc.samples as f64 / sampling_seconds.max(1e-9),
        threads,
        converged,
        convergence: curve,
        reachable_bins: m.reachable_bins,
        reachable_voxels: m.reachable_voxels,
        payload_bytes: map.payload_len() as u64,
    };
    Ok((map, report))
}

/// Crop to the reachable voxels and lay out the map's sections.
fn compact(mut meta: MapMeta, grid: &Grid, acc: &Acc, t0: Instant) -> CapabilityMap {
    let o = grid.orientations();
    let dof = meta.dof;
    // Cropped box.
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for v in 0..grid.voxel_count() {
        if acc.vox[v] > 0 {
            let c = grid.voxel_coords(v as u32);
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
    }
    let bbox = VoxelBox {
        lo,
        dims: [
            (hi[0] - lo[0] + 1) as u32,
            (hi[1] - lo[1] + 1) as u32,
            (hi[2] - lo[2] + 1) as u32,
        ],
    };
    let out = grid.with_box(bbox);
    let words = o.div_ceil(64);
    let mut voxel_index = vec![u32::MAX; bbox.count()];
    let mut voxel_coords = Vec::new();
    let mut voxel_counts = Vec::new();
    let mut voxel_rank = vec![0u32];
    let mut voxel_bits: Vec<u64> = Vec::new();
    let mut bin_counts: Vec<u8> = Vec::new();
    let mut reps: Vec<u16> = Vec::new();
    for nv in 0..bbox.count() as u32 {
        let c = out.voxel_coords(nv);
        let v = grid
            .voxel_number(c)
            .expect("the cropped box lies in the build box") as usize;
        if acc.vox[v] == 0 {
            continue;
        }
        voxel_index[nv as usize] = voxel_coords.len() as u32;
        voxel_coords.push(nv);
        voxel_counts.push(acc.vox[v]);
        let row = &acc.counts[v * o..(v + 1) * o];
        let mut bits = vec![0u64; words];
        for (ori, &n) in row.iter().enumerate() {
            if n > 0 {
                bits[ori / 64] |= 1 << (ori % 64);
                bin_counts.push(n);
            }
        }
        voxel_bits.extend_from_slice(&bits);
        voxel_rank.push(bin_counts.len() as u32);
        for f in 0..REP_FACES {
            let s = v * REP_FACES + f;
            if acc.rep_key[s] == u64::MAX {
                reps.extend(std::iter::repeat_n(u16::MAX, dof));
            } else {
                reps.extend_from_slice(&acc.rep_q[s * dof..(s + 1) * dof]);
            }
        }
    }
    let nvox = voxel_coords.len();
    let inv_words = nvox.div_ceil(64);
    let mut inverse_bits = vec![0u64; o * inv_words];
    for c in 0..nvox {
        let bits = &voxel_bits[c * words..(c + 1) * words];
        for (w, &x) in bits.iter().enumerate() {
            let mut x = x;
            while x != 0 {
                let b = x.trailing_zeros() as usize;
                x &= x - 1;
                let ori = w * 64 + b;
                inverse_bits[ori * inv_words + c / 64] |= 1 << (c % 64);
            }
        }
    }
    let mut inverse_rot = Vec::with_capacity(o * 4);
    for ori in 0..o as u32 {
        let r = out.orientation_matrix(ori);
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r.transpose()));
        let q = q.quaternion();
        inverse_rot.extend_from_slice(&[q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
    }
    let directions: Vec<f64> = out
        .lattice()
        .directions()
        .iter()
        .flat_map(|d| [d.x, d.y, d.z])
        .collect();
    meta.bbox = bbox;
    meta.reachable_bins = bin_counts.len() as u64;
    meta.reachable_voxels = nvox as u64;
    meta.build_seconds = t0.elapsed().as_secs_f64();
    CapabilityMap::from_parts(
        meta,
        out,
        &voxel_index,
        &voxel_coords,
        &voxel_counts,
        &voxel_rank,
        &voxel_bits,
        &bin_counts,
        &reps,
        &inverse_bits,
        &inverse_rot,
        &directions,
    )
}
