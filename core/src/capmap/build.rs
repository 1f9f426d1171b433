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
//! joint, a chunk of 65 536 random samples, or a chunk of frontier seeds) draw their numbers from
//! the seed and their own index, and every merge (saturating count sums, representative = minimum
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
//! direction cell by its planes, roll interval; up to six steps, each only while the last halved
//! the residual; joints clamped at their limits, or with [`Frontier::hold_limits`] held there
//! while the others are re-solved). Each iterate is a configuration: FK, self-collision and D
//! like a uniform sample, recorded when it lands collision-free in an unreached bin, and seeding
//! the next round. Rounds
//! run until no new bin turns up (a flood fill of bin space through joint space); an unreached bin
//! gets at most 32 attempts per stage (few reachable bins need more than two, but a cap of two left
//! 2–5 % of them to the next stage). Completion configurations are not uniform, so they mark their
//! bin and voxel reached (count at least 1) without adding to the counts, which stay counts of
//! uniform samples.
//!
//! Mirrored draws ([`BuildOptions::mirrored_draws`], for checking the mirror): the right arm is
//! sampled at the mirror images of the left arm's draws, and its completion takes seeds and
//! neighbour bins in their mirror images' order, so that it follows the left arm's build step for
//! step and the two maps differ by the model's asymmetry and floating point only.
//!
//! Convergence: the reachable-bin count is taken at checkpoints that (at least) double the total
//! count of configurations evaluated (uniform samples and completion iterates alike: each stage
//! draws as many new uniform samples as all configurations so far, then completes around their
//! new bins); the build stops when a doubling grew it by less than `growth_threshold` (1 %).
//! An explicit sample count is a count of uniform samples (the completion adds to it).

use super::grid::{Bin, Grid};
use super::map::{approach_face, quantize, CapabilityMap, ConvergencePoint, MapMeta, REP_FACES};
use super::{CapmapError, GridParams, VoxelBox};
use crate::kinematics::{
    fk_all, fk_finish, fk_joint, ArmChain, ArmScratch, CollisionScratch, Frame, SelfCollision,
};
use crate::robot::{Robot, Side};
use nalgebra::{Rotation3, UnitQuaternion};
use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet, VecDeque};
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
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
    /// Completion phase (adaptive sampling around configurations that reached new bins);
    /// None: the initial sampler throughout.
    pub frontier: Option<Frontier>,
    /// Draw the initial sampler's configurations for the other arm and reflect them into this one
    /// (joint signs of [`Robot::mirror_signs`]): with the same seed, a right-arm build then
    /// samples the mirror images of a left-arm build's samples (common random numbers), and its
    /// completion takes seeds and neighbour bins in the order of their mirror images, so the two
    /// maps differ only where the model or the reflection does (and floating point at bin
    /// edges), not by sampling noise. Refused when the arms are not mirror images (kinematics or
    /// limits).
    pub mirrored_draws: bool,
}

/// The completion phase of a build (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Samples of the initial sampler before the phase starts (it starts at the first checkpoint
    /// at or after this count).
    pub after: u64,
    /// Damped least-squares steps towards each unreached neighbour bin of a seed, at most (a step
    /// follows only while the last one halved the residual).
    pub iterations: u32,
    /// Aim: the step targets this fraction of the neighbour bin's half-widths (< 1: inside it).
    pub aim: f64,
    /// Lattice neighbours of a direction tried as neighbour bins (at most 16).
    pub direction_neighbours: usize,
    /// Seeds per round: new bins found in a round seed the rounds after it.
    pub round_seeds: usize,
    /// Also try the rolls beside the matching roll at each neighbour direction (the diagonal
    /// neighbours in direction × roll). Off by default: on H1-2 they are 42 % of the completion's
    /// configurations for 0.45 % more bins (the flood reaches most of them through a direction
    /// step and a roll step). Maps stored before the option had them (a missing field reads as on).
    #[serde(default = "diagonal_rolls_before_the_option")]
    pub diagonal_rolls: bool,
    /// Steps hold the joints they would carry past a limit at the limit and re-solve for the
    /// others (see `Normal::step`), instead of clamping them. Off by default: the maps gain bins
    /// that need a joint at its limit while the others make up for it (reference grid to
    /// 0.05 m × 50 × 8: H1-2 1.5–2.4 %, G1 1.0–1.4 %, H1 0.3–0.4 %), and the builds take up to
    /// 20 % longer (G1 10 % at the reference grid, H1-2 20 % at 0.04 m). (Not stored when off,
    /// so the settings keys and files of maps built before the option stay as they were.)
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold_limits: bool,
}

fn diagonal_rolls_before_the_option() -> bool {
    true
}

impl Default for Frontier {
    fn default() -> Self {
        Frontier {
            after: 1 << 22,
            iterations: 6,
            aim: 0.95,
            direction_neighbours: 6,
            round_seeds: 1 << 12,
            diagonal_rolls: false,
            hold_limits: false,
        }
    }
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
            frontier: Some(Frontier::default()),
            mirrored_draws: false,
        }
    }
}

/// Revision of the build algorithm: raised whenever a change makes the same options build a
/// different map, so that maps cached by earlier revisions are not taken for this one's.
pub const BUILD_REVISION: u32 = 3;

impl BuildOptions {
    /// A short hash of everything that decides which map these options build (all but the grid,
    /// which names the cache file on its own, and the memory limit), with [`BUILD_REVISION`].
    pub fn settings_key(&self) -> String {
        self.settings_key_at(BUILD_REVISION)
    }

    /// [`Self::settings_key`] as build revision `revision` (1 ..= [`BUILD_REVISION`]) computed it:
    /// how the maps cache tells the files of earlier revisions.
    ///
    /// ```
    /// use trocar::capmap::BuildOptions;
    /// let o = BuildOptions::default();
    /// assert_eq!(o.settings_key_at(trocar::capmap::build::BUILD_REVISION), o.settings_key());
    /// assert_eq!(o.settings_key_at(2), "2c5a2418"); // as revision 2 (commit 9737c3e^) keyed it
    /// ```
    pub fn settings_key_at(&self, revision: u32) -> String {
        use sha2::{Digest, Sha256};
        let mut text = serde_json::json!({
            "revision": revision,
            "sampler": self.sampler,
            "seed": self.seed,
            "samples": self.samples,
            "growth_threshold": self.growth_threshold,
            "first_checkpoint": self.first_checkpoint,
            "max_samples": self.max_samples,
            "frontier": self.frontier,
        });
        // (Before revision 3 the completion always tried the diagonal rolls and clamped at the
        // limits, and had no fields for them.)
        if revision < 3 {
            if let Some(f) = text.get_mut("frontier").and_then(|f| f.as_object_mut()) {
                f.remove("diagonal_rolls");
                f.remove("hold_limits");
            }
        }
        // (Only when set, so that the keys of maps cached before the option stay valid.)
        if self.mirrored_draws {
            text["mirrored_draws"] = true.into();
        }
        let text = text.to_string();
        // (Hex like the model hash's, cut to 8 digits.)
        format!("{:x}", Sha256::digest(text.as_bytes()))[..8].to_string()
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
    /// Samples at which the completion phase started (None: it did not run).
    pub frontier_from: Option<u64>,
    /// Of `samples`: configurations of the completion phase's IK steps, and uniform samples.
    pub frontier_samples: u64,
    pub uniform_samples: u64,
    /// Seeds (configurations of newly reached bins) the completion phase started from.
    pub frontier_seeds: u64,
}

const CHUNK: u64 = 1 << 16;
/// Damping of the completion phase's least-squares steps.
const LAMBDA: f64 = 1e-3;
/// Attempts of the completion phase per unreached bin and stage.
const MAX_TRIES: u8 = 32;
/// A completion attempt takes another step only when the last one cut the residual's norm to
/// less than this fraction.
const CONTINUE_RATIO: f64 = 0.5;
/// Lattice neighbours of a direction the completion tries at most.
const MAX_DIR_NBRS: usize = 16;
/// Frontier seeds per work unit.
const SEED_CHUNK: usize = 256;
/// Seed keys of mirrored draws (see `Ctx::seed_key`): bits per voxel coordinate (offset by
/// `KEY_OFFSET`) and for the orientation.
const KEY_AXIS_BITS: u32 = 12;
const KEY_OFFSET: i32 = 1 << (KEY_AXIS_BITS - 1);
const KEY_ORIENTATION_BITS: u32 = 64 - 3 * KEY_AXIS_BITS;
/// Sample ids of frontier samples (for the representative keys) have this bit set.
const FRONTIER_ID: u64 = 1 << 63;

/// Hasher for bin indices (already well spread after a mix).
#[derive(Default)]
struct BinHasher(u64);

impl Hasher for BinHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = splitmix(self.0 ^ b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = splitmix(self.0 ^ x);
    }
}

/// A bin first reached in the current round: its sample of least key so far.
#[derive(Clone, Copy)]
struct NewBin {
    key: u64,
    q: [f64; MAX_DOF],
}

/// A frontier seed: a configuration that reached a new bin, and the bin.
#[derive(Clone, Copy)]
struct Seed {
    bin: u64,
    q: [f32; MAX_DOF],
}

/// Whether sample (ka, qa) precedes (kb, qb): by key, ties by the configuration's bits.
fn precedes(ka: u64, qa: &[f64; MAX_DOF], kb: u64, qb: &[f64; MAX_DOF]) -> bool {
    sample_order(ka, qa, kb, qb).is_lt()
}

/// The order of [`precedes`].
fn sample_order(ka: u64, qa: &[f64; MAX_DOF], kb: u64, qb: &[f64; MAX_DOF]) -> std::cmp::Ordering {
    (ka, qa.map(f64::to_bits)).cmp(&(kb, qb.map(f64::to_bits)))
}
/// Samples counted at once (see [`Acc::flush`]).
const BATCH: usize = 64;
/// Largest arm handled.
use super::boxik::{norm2, CellPlanes, CellTarget, MAX_DOF};
use super::huge::HugeArray;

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
    /// The joint intervals the initial sampler draws from: this arm's, or (mirrored draws) the
    /// other arm's with the signs that reflect a draw into this arm.
    draw: Draw,
    coll: &'a SelfCollision,
    grid: &'a Grid,
    seed: u64,
    o: usize,
    /// Stratified: points per joint, pass size, samples per unit (first-joint value).
    n: Vec<usize>,
    pass: u64,
    subtree: Vec<u64>,
    /// Bins reached before the current round (bitset; empty without a frontier phase). Written
    /// only between rounds.
    reached: &'a [AtomicU64],
    /// Attempts of the completion phase at each unreached bin in this stage (written only between
    /// rounds): a bin gets at most `MAX_TRIES` attempts per stage, from different seeds.
    tries: &'a [AtomicU8],
    /// Lattice neighbours of each direction, and the direction cells' inscribed radius.
    dir_nbrs: Vec<Vec<u16>>,
    dir_half: f64,
    /// `nbr_roll[o * D + j]`: the roll bin, about the `j`-th neighbour direction of orientation
    /// bin `o`'s direction, of `o`'s centre rotation (D = neighbours per direction).
    nbr_roll: Vec<u16>,
    /// The direction cells' planes (the completion's targets are the bins' exact shapes).
    planes: CellPlanes,
}

impl Ctx<'_> {
    /// Mirrored draws: the completion also takes its seeds and their neighbours in the order of
    /// their mirror images, so that it follows the other arm's build step for step.
    #[inline]
    fn mirrored(&self) -> bool {
        self.draw.sign.is_some()
    }

    /// The completion takes new bins in the order of this key: the bin index or, with mirrored
    /// draws, the (x, y, z, orientation) order of the bin's mirror image — the order the other
    /// arm's build takes the corresponding bins in.
    fn seed_key(&self, bin: u64) -> u64 {
        if !self.mirrored() {
            return bin;
        }
        let g = self.grid;
        let b = g.bin(bin);
        let (c, o) = g.mirror_parts(g.voxel_coords(b.voxel), b.orientation);
        let axis = |v: i32| (v + KEY_OFFSET) as u64;
        ((axis(c[0]) << (2 * KEY_AXIS_BITS) | axis(c[1]) << KEY_AXIS_BITS | axis(c[2]))
            << KEY_ORIENTATION_BITS)
            | o as u64
    }

    /// The bin of a [`Self::seed_key`].
    fn seed_bin(&self, key: u64) -> u64 {
        if !self.mirrored() {
            return key;
        }
        let g = self.grid;
        let mask = (1u64 << KEY_AXIS_BITS) - 1;
        let v = key >> KEY_ORIENTATION_BITS;
        let axis = |shift: u32| ((v >> shift) & mask) as i32 - KEY_OFFSET;
        let c = [axis(2 * KEY_AXIS_BITS), axis(KEY_AXIS_BITS), axis(0)];
        let o = (key & ((1 << KEY_ORIENTATION_BITS) - 1)) as u32;
        let (c, o) = g.mirror_parts(c, o);
        let voxel = g
            .voxel_number(c)
            .expect("a seed key is the image of a bin of this grid");
        g.index(Bin {
            voxel,
            orientation: o,
        })
    }

    #[inline]
    fn was_reached(&self, bin: usize) -> bool {
        self.reached[bin / 64].load(Ordering::Relaxed) >> (bin % 64) & 1 == 1
    }

    #[inline]
    fn tried_out(&self, bin: usize) -> bool {
        self.tries[bin].load(Ordering::Relaxed) >= MAX_TRIES
    }

    /// Prefetch what [`Self::was_reached`] and [`Self::tried_out`] read for `bin`.
    #[inline]
    fn prefetch(&self, bin: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: prefetch is a hint; the addresses are in bounds.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(self.reached.as_ptr().add(bin / 64) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(self.tries.as_ptr().add(bin) as *const i8);
        }
    }
}

/// The joint intervals the initial sampler draws from, and the signs that take a draw into the
/// built arm's joint space.
struct Draw {
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// None: this arm's own draws.
    sign: Option<Vec<f64>>,
}

impl Draw {
    /// Draws of `side`'s own joints, or (`mirrored`) of the other arm's reflected into `side`'s.
    fn new(robot: &Robot, side: Side, mirrored: bool) -> Result<Draw, CapmapError> {
        let arm = robot.arm(side);
        if !mirrored {
            return Ok(Draw {
                lower: arm.lower.clone(),
                upper: arm.upper.clone(),
                sign: None,
            });
        }
        let from = side.other();
        let other = robot.arm(from);
        let not_mirror = |why: String| {
            CapmapError::BadOptions(format!(
                "mirrored draws: the {side} arm of {} is not the mirror image of the {from} arm ({why})",
                robot.name()
            ))
        };
        let sign = robot
            .mirror_signs(from)
            .ok_or_else(|| not_mirror("kinematics".into()))?;
        for (j, &sj) in sign.iter().enumerate() {
            let (a, b) = (sj * other.lower[j], sj * other.upper[j]);
            let (lo, hi) = (a.min(b), a.max(b));
            if (lo - arm.lower[j]).abs() > 1e-9 || (hi - arm.upper[j]).abs() > 1e-9 {
                return Err(not_mirror(format!(
                    "joint {j}: limits [{}, {}] against the reflected [{lo}, {hi}]",
                    arm.lower[j], arm.upper[j]
                )));
            }
        }
        Ok(Draw {
            lower: other.lower.clone(),
            upper: other.upper.clone(),
            sign: Some(sign),
        })
    }

    /// Joint `j`'s value at fraction `u` of its drawn interval.
    #[inline]
    fn at(&self, arm: &ArmChain, j: usize, u: f64) -> f64 {
        self.to_arm(arm, j, self.lower[j] + (self.upper[j] - self.lower[j]) * u)
    }

    /// A drawn value `v` of joint `j` in `arm`'s joint space: reflected, and clamped into the
    /// limits (a reflected draw may round outside them by an ulp).
    #[inline]
    fn to_arm(&self, arm: &ArmChain, j: usize, v: f64) -> f64 {
        match &self.sign {
            None => v,
            Some(s) => (s[j] * v).clamp(arm.lower[j], arm.upper[j]),
        }
    }
}

/// For every orientation bin `o` and neighbour `j` of its direction (in `dir_nbrs`), the roll bin
/// of `o`'s centre rotation about that neighbour direction.
fn neighbour_rolls(g: &Grid, dir_nbrs: &[Vec<u16>]) -> Vec<u16> {
    let nd = dir_nbrs.first().map_or(0, Vec::len);
    let mut out = Vec::with_capacity(g.orientations() * nd);
    for o in 0..g.orientations() as u32 {
        let r = g.orientation_matrix(o);
        let (x, y) = (r.column(0).into(), r.column(1).into());
        let (k, _) = g.split(o);
        debug_assert_eq!(dir_nbrs[k as usize].len(), nd);
        for &k2 in &dir_nbrs[k as usize] {
            out.push(g.roll_bin_of(k2 as usize, &x, &y) as u16);
        }
    }
    out
}

/// The bins of the (up to six) face-adjacent voxels of `b` at its orientation; `mirrored`: in the
/// order of their mirror images (y reversed).
#[inline]
fn voxel_neighbours(g: &Grid, b: Bin, mirrored: bool) -> ([u64; 6], usize) {
    let mut out = [0u64; 6];
    let mut m = 0;
    let c = g.voxel_coords(b.voxel);
    for a in 0..3 {
        let steps = if a == 1 && mirrored { [1, -1] } else { [-1, 1] };
        for s in steps {
            let mut cc = c;
            cc[a] += s;
            if let Some(v) = g.voxel_number(cc) {
                out[m] = g.index(Bin {
                    voxel: v,
                    orientation: b.orientation,
                });
                m += 1;
            }
        }
    }
    (out, m)
}

/// Per-thread accumulator over the build box.
struct Acc {
    counts: HugeArray<u8>,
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
    /// Collect samples in bins not in `Ctx::reached` (frontier seeds) during this round.
    collect: bool,
    /// Whether samples are uniform (they add to the counts) or targeted (they only mark a bin
    /// and its voxel reached: count at least 1).
    uniform: bool,
    new_bins: HashMap<u64, NewBin, BuildHasherDefault<BinHasher>>,
    jac: nalgebra::Matrix6xX<f64>,
    jac0: nalgebra::Matrix6xX<f64>,
    normal0: super::boxik::Normal,
    /// Scratch of the later steps (each at its own configuration).
    normal1: super::boxik::Normal,
    fk0: ArmScratch,
    /// Bins this thread tried to reach in the current round.
    attempted: Vec<u64>,
    /// Bins reached by the current work unit of the completion phase (later seeds of the unit
    /// skip them; per unit, so which thread runs which unit does not matter).
    unit_hits: HashSet<u64, BuildHasherDefault<BinHasher>>,
    /// Bins and voxels reached by targeted (completion) samples: bitsets, merged by OR, so a
    /// bin's count stays its uniform count (at least 1 when marked) whatever the threads.
    marks: HugeArray<u64>,
    vox_marks: Vec<u64>,
}

impl Acc {
    fn new(ctx: &Ctx) -> Acc {
        let v = ctx.grid.voxel_count();
        let dof = ctx.arm.dof();
        Acc {
            counts: HugeArray::zeroed(v * ctx.o),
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
            collect: false,
            uniform: true,
            new_bins: HashMap::default(),
            jac: nalgebra::Matrix6xX::zeros(dof),
            jac0: nalgebra::Matrix6xX::zeros(dof),
            normal0: super::boxik::Normal::default(),
            normal1: super::boxik::Normal::default(),
            fk0: ArmScratch::new(ctx.arm),
            attempted: Vec::new(),
            unit_hits: HashSet::default(),
            marks: HugeArray::zeroed(if ctx.reached.is_empty() {
                0
            } else {
                (v * ctx.o).div_ceil(64)
            }),
            vox_marks: vec![0; v.div_ceil(64)],
        }
    }

    /// Record a collision-free configuration `q` (in `self.q`) with pose `f`.
    #[inline(always)]
    fn record(&mut self, ctx: &Ctx, f: &Frame, id: u64) {
        let Some(v) = ctx.grid.voxel_of(&f.p) else {
            self.free += 1;
            self.outside += 1;
            return;
        };
        let o = ctx.grid.orientation_of(&f.r);
        self.record_in(
            ctx,
            f,
            id,
            Bin {
                voxel: v,
                orientation: o,
            },
        );
    }

    /// [`Self::record`] when the bin `b` of `f` is known.
    #[inline(always)]
    fn record_in(&mut self, ctx: &Ctx, f: &Frame, id: u64, b: Bin) {
        self.free += 1;
        let (v, o) = (b.voxel, b.orientation);
        let bin = v as usize * ctx.o + o as usize;
        // Representative: nearest the voxel centre (tie: a hash of the sample).
        let h = ctx.grid.params.voxel;
        let mut d2 = 0.0;
        for a in 0..3 {
            let centre = (super::grid::fast_floor(f.p[a] / h) + 0.5) * h;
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
            if self.collect {
                _mm_prefetch::<_MM_HINT_T0>(ctx.reached.as_ptr().add(bin / 64) as *const i8);
            }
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
            if self.uniform {
                let c = &mut self.counts[p.bin];
                *c = c.saturating_add(1);
            } else {
                self.marks[p.bin / 64] |= 1 << (p.bin % 64);
            }
            if self.collect && !ctx.was_reached(p.bin) {
                let e = self.new_bins.entry(p.bin as u64).or_insert(NewBin {
                    key: u64::MAX,
                    q: [f64::INFINITY; MAX_DOF],
                });
                if precedes(p.key, &p.q, e.key, &e.q) {
                    e.key = p.key;
                    e.q = p.q;
                }
            }
        }
        let dof = self.q.len();
        for p in &self.pending {
            let v = p.voxel as usize;
            if self.uniform {
                self.vox[v] = self.vox[v].saturating_add(1);
            } else {
                self.vox_marks[v / 64] |= 1 << (v % 64);
            }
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
                self.q[j] = ctx.draw.at(arm, j, unit_f64(&mut rng));
            }
            let f = fk_all(arm, &mut self.fk, &self.q);
            self.samples += 1;
            if ctx.coll.check(&self.fk, &mut self.cs) {
                continue;
            }
            self.record(ctx, &f, id);
        }
    }

    /// Frontier unit: for each seed, every neighbour bin of its bin (the 6 face-adjacent voxels,
    /// the nearest lattice directions at the seed bin's roll, and beside it with diagonal rolls;
    /// the two adjacent rolls) that was not reached before the round gets `iterations` damped
    /// least-squares steps from the seed's configuration towards the neighbour bin. Every iterate
    /// is a configuration: FK'd and counted as a sample, and recorded (as a targeted sample) when
    /// collision-free in a bin not reached before the round.
    fn frontier_unit(&mut self, ctx: &Ctx, fr: &Frontier, seeds: &[Seed], first: u64) {
        let arm = ctx.arm;
        let g = ctx.grid;
        let dof = arm.dof();
        let rolls = g.params.rolls;
        let mut nbrs = [0u64; 6 + MAX_DIR_NBRS * 3 + 2];
        self.unit_hits.clear();
        // The next seed's neighbour voxels (found one seed ahead) are far apart in the bitset and
        // the tries: their words are fetched while the seed before is worked on.
        let mut ahead = seeds
            .first()
            .map(|sd| voxel_neighbours(g, g.bin(sd.bin), ctx.mirrored()));
        for (i, sd) in seeds.iter().enumerate() {
            let id0 = (first + i as u64) * 64 * fr.iterations as u64;
            let b = g.bin(sd.bin);
            for j in 0..dof {
                self.q[j] = sd.q[j] as f64;
            }
            let (vn, mut m) = ahead.unwrap_or_else(|| voxel_neighbours(g, b, ctx.mirrored()));
            ahead = seeds
                .get(i + 1)
                .map(|next| voxel_neighbours(g, g.bin(next.bin), ctx.mirrored()));
            if let Some((vn1, m1)) = &ahead {
                for &nb in &vn1[..*m1] {
                    ctx.prefetch(nb as usize);
                }
            }
            // Neighbour bins.
            nbrs[..m].copy_from_slice(&vn[..m]);
            let (k, r) = g.split(b.orientation);
            let nd = ctx.dir_nbrs[k as usize].len();
            for (jn, &k2) in ctx.dir_nbrs[k as usize].iter().enumerate() {
                // The bin centre's roll seen from the neighbour direction (tabled), and (diagonal
                // rolls) the rolls beside it.
                let r2 = ctx.nbr_roll[b.orientation as usize * nd + jn] as u32;
                let around = if rolls <= 2 || !fr.diagonal_rolls {
                    [0, 0, 0]
                } else if ctx.mirrored() {
                    // (The mirror reverses the rolls: r + 1 is the image of r − 1.)
                    [0, rolls - 1, 1]
                } else {
                    [0, 1, rolls - 1]
                };
                for (i, dr) in around.into_iter().enumerate() {
                    if i > 0 && dr == 0 {
                        continue;
                    }
                    nbrs[m] = g.index(Bin {
                        voxel: b.voxel,
                        orientation: k2 as u32 * rolls + (r2 + dr) % rolls,
                    });
                    m += 1;
                }
            }
            if rolls > 1 {
                let (up, down) = ((r + 1) % rolls, (r + rolls - 1) % rolls);
                for r2 in if ctx.mirrored() {
                    [down, up]
                } else {
                    [up, down]
                } {
                    nbrs[m] = g.index(Bin {
                        voxel: b.voxel,
                        orientation: k * rolls + r2,
                    });
                    m += 1;
                }
            }
            // The seed's FK (and factor) only once a neighbour is to be attempted: a fifth of the
            // seeds have none left.
            let (mut factored, mut seed_ok, mut f0) = (false, false, None);
            for (t, &nb) in nbrs[..m].iter().enumerate() {
                let nbi = nb as usize;
                // (Not this thread's own counts: which thread runs which seed must not matter.)
                if ctx.was_reached(nbi) || ctx.tried_out(nbi) || self.unit_hits.contains(&nb) {
                    continue;
                }
                self.attempted.push(nb);
                let target = CellTarget::new(g, &ctx.planes, g.bin(nb), ctx.dir_half, fr.aim);
                for j in 0..dof {
                    self.q[j] = sd.q[j] as f64;
                }
                let f0 = f0.get_or_insert_with(|| fk_all(arm, &mut self.fk0, &self.q));
                let mut e = target.residual(f0);
                for it in 0..fr.iterations {
                    let ok = if it == 0 {
                        // The seed's factor serves every neighbour's first step.
                        if !factored {
                            factored = true;
                            seed_ok = self.normal0.factor(
                                arm,
                                &self.fk0,
                                &mut self.jac0,
                                target.w,
                                LAMBDA,
                            );
                        }
                        seed_ok
                            && self.normal0.step(
                                arm,
                                &self.jac0,
                                target.w,
                                &e,
                                &mut self.q,
                                fr.hold_limits,
                            )
                    } else {
                        target.step(
                            arm,
                            &self.fk,
                            &mut self.jac,
                            &e,
                            LAMBDA,
                            &mut self.q,
                            &mut self.normal1,
                            fr.hold_limits,
                        )
                    };
                    if !ok {
                        break;
                    }
                    let f = fk_all(arm, &mut self.fk, &self.q);
                    self.samples += 1;
                    let Some(hb) = g.discretize_frame(&f) else {
                        break;
                    };
                    let hit = g.index(hb);
                    if !ctx.was_reached(hit as usize) && !ctx.coll.check(&self.fk, &mut self.cs) {
                        let id = FRONTIER_ID | (id0 + t as u64 * fr.iterations as u64 + it as u64);
                        self.record_in(ctx, &f, id, hb);
                        self.unit_hits.insert(hit);
                    }
                    if hit == nb || it + 1 == fr.iterations {
                        break;
                    }
                    // Another step only while the residual shrinks fast: of H1-2's attempts whose
                    // first step left more than half the residual (10 M at 0.04 m × 50 × 8), 0.08 %
                    // entered the bin on the second; those steps were a third of the phase.
                    let e1 = target.residual(&f);
                    if norm2(&e1) > CONTINUE_RATIO * CONTINUE_RATIO * norm2(&e) {
                        break;
                    }
                    e = e1;
                }
            }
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
            let (lower, upper) = (ctx.draw.lower[j], ctx.draw.upper[j]);
            let step = (upper - lower) / n as f64;
            self.sc[j].clear();
            for t in 0..n {
                let q = ctx.draw.to_arm(arm, j, lower + (t as f64 + shift) * step);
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
        for (a, b) in self.marks.iter_mut().zip(o.marks.iter()) {
            *a |= *b;
        }
        for (a, b) in self.vox_marks.iter_mut().zip(&o.vox_marks) {
            *a |= *b;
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

/// Reachable bins and voxels of the union of the accumulators.
fn union_counts(accs: &[Acc]) -> (u64, u64) {
    let words = accs[0].counts.len().div_ceil(64);
    let bins = (0..words)
        .map(|w| reached_word(accs, w).count_ones() as u64)
        .sum();
    let voxels = (0..accs[0].vox.len())
        .filter(|&v| accs.iter().any(|a| voxel_reached(a, v)))
        .count() as u64;
    (bins, voxels)
}

fn voxel_reached(a: &Acc, v: usize) -> bool {
    a.vox[v] != 0 || a.vox_marks[v / 64] >> (v % 64) & 1 == 1
}

/// Reached bins `64 w .. 64 w + 64` of the union of the accumulators (counts or marks).
fn reached_word(accs: &[Acc], w: usize) -> u64 {
    let n = accs[0].counts.len();
    let lo = w * 64;
    let hi = (lo + 64).min(n);
    let mut bits = 0u64;
    let mut i = lo;
    while i + 8 <= hi {
        let mut x = 0u64;
        for a in accs {
            x |= u64::from_le_bytes(a.counts[i..i + 8].try_into().expect("8 bytes"));
        }
        // High bit of every non-zero byte, gathered into 8 bits (byte k -> bit k).
        const L: u64 = 0x7f7f_7f7f_7f7f_7f7f;
        let h = (((x & L) + L) | x) & !L;
        bits |= ((h >> 7).wrapping_mul(0x0102_0408_1020_4080) >> 56) << (i - lo);
        i += 8;
    }
    for j in i..hi {
        if accs.iter().any(|a| a.counts[j] != 0) {
            bits |= 1 << (j - lo);
        }
    }
    for a in accs {
        bits |= a.marks.get(w).copied().unwrap_or(0);
    }
    bits
}

/// Run work units `0..units` on the accumulators (one rayon task each, units handed out by an
/// atomic counter), flushing each unit's pending samples and reporting progress.
fn run_units<F>(
    ctx: &Ctx,
    accs: &mut [Acc],
    done: &AtomicU64,
    progress: &(dyn Fn(BuildEvent) + Sync),
    units: u64,
    work: F,
) where
    F: Fn(&mut Acc, u64) + Sync,
{
    let counter = AtomicU64::new(0);
    rayon::scope(|s| {
        for acc in accs.iter_mut() {
            let (counter, work) = (&counter, &work);
            s.spawn(move |_| loop {
                let u = counter.fetch_add(1, Ordering::Relaxed);
                if u >= units {
                    break;
                }
                let before = acc.samples;
                work(acc, u);
                acc.flush(ctx);
                let n = acc.samples - before;
                let total = done.fetch_add(n, Ordering::Relaxed) + n;
                progress(BuildEvent::Progress { samples: total });
            });
        }
    });
}

/// Set `reached` to the union of the accumulators' reached bins.
fn mark_reached(accs: &[Acc], reached: &[AtomicU64]) {
    reached
        .par_iter()
        .enumerate()
        .for_each(|(w, r)| r.store(reached_word(accs, w), Ordering::Relaxed));
}

/// The bins the accumulators found new in the round, each with its sample of least key, in the
/// order of [`Ctx::seed_key`] (bin order unless the draws are mirrored), as seeds (empties the
/// accumulators' lists). Each thread sorts its own list, then the sorted lists are merged.
fn take_new_bins(ctx: &Ctx, accs: &mut [Acc]) -> Vec<Seed> {
    let lists: Vec<Vec<(u64, NewBin)>> = accs
        .par_iter_mut()
        .map(|a| {
            // Moved out, not drained: a drain visits every bucket, and the table keeps the
            // capacity of the uniform stage (millions of bins) through thousands of rounds of a
            // few thousand.
            let mut v: Vec<(u64, NewBin)> = std::mem::take(&mut a.new_bins)
                .into_iter()
                .map(|(bin, n)| (ctx.seed_key(bin), n))
                .collect();
            a.new_bins.reserve(v.len().min(1 << 16));
            v.sort_unstable_by(new_bin_order);
            v
        })
        .collect();
    let mut all = lists.into_iter().reduce(merge_sorted).unwrap_or_default();
    // Sorted, so the first entry of a bin is its sample of least key.
    all.dedup_by_key(|e| e.0);
    all.into_iter()
        .map(|(key, n)| Seed {
            bin: ctx.seed_bin(key),
            q: n.q.map(|v| v as f32),
        })
        .collect()
}

/// New-bin entries by bin, then by sample ([`sample_order`]).
fn new_bin_order(a: &(u64, NewBin), b: &(u64, NewBin)) -> std::cmp::Ordering {
    a.0.cmp(&b.0)
        .then_with(|| sample_order(a.1.key, &a.1.q, b.1.key, &b.1.q))
}

/// The merge of two lists sorted by [`new_bin_order`].
fn merge_sorted(a: Vec<(u64, NewBin)>, b: Vec<(u64, NewBin)>) -> Vec<(u64, NewBin)> {
    let mut m = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if new_bin_order(&a[i], &b[j]).is_le() {
            m.push(a[i]);
            i += 1;
        } else {
            m.push(b[j]);
            j += 1;
        }
    }
    m.extend_from_slice(&a[i..]);
    m.extend_from_slice(&b[j..]);
    m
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
    if let Some(fr) = &opts.frontier {
        if fr.iterations == 0 || fr.round_seeds == 0 || !(fr.aim > 0.0 && fr.aim <= 1.0) {
            return Err(CapmapError::BadOptions(format!(
                "frontier: iterations and round_seeds must be positive and aim in (0, 1] ({fr:?})"
            )));
        }
    }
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
        let b = grid.bbox;
        let fits = (0..3).all(|a| {
            let (lo, hi) = (b.lo[a] as i64, b.lo[a] as i64 + b.dims[a] as i64);
            // (With a margin of one: y is mirrored to −y − 1.)
            lo > -(KEY_OFFSET as i64) && hi < KEY_OFFSET as i64
        });
        if !fits || grid.orientations() as u64 >= 1 << KEY_ORIENTATION_BITS {
            return Err(CapmapError::BadOptions(format!(
                "mirrored draws: the grid ({:?} voxels from {:?}, {} orientations) is too large to order the completion's seeds by their mirror images",
                b.dims, b.lo, grid.orientations()
            )));
        }
    }
    let threads = rayon::current_num_threads().max(1);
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
    let with_frontier = opts.frontier.is_some() as usize;
    let reached: HugeArray<AtomicU64> =
        HugeArray::zeroed(with_frontier * grid.bin_count().div_ceil(64) as usize);
    let tries: HugeArray<AtomicU8> = HugeArray::zeroed(with_frontier * grid.bin_count() as usize);
    let dir_nbrs = super::boxik::direction_neighbours(
        grid.lattice().directions(),
        opts.frontier
            .as_ref()
            .map_or(0, |f| f.direction_neighbours)
            .min(MAX_DIR_NBRS)
            .min(grid.params.directions as usize - 1),
    );
    // Mirrored draws: each direction's neighbours in the order of its mirror image's (the
    // lattice is mirror-symmetric, but ties in distance are broken by index).
    let dir_nbrs = if opts.mirrored_draws {
        let l = grid.lattice();
        (0..dir_nbrs.len())
            .map(|k| {
                dir_nbrs[l.mirror(k)]
                    .iter()
                    .map(|&j| l.mirror(j as usize) as u16)
                    .collect()
            })
            .collect()
    } else {
        dir_nbrs
    };
    let nbr_roll = neighbour_rolls(&grid, &dir_nbrs);
    let ctx = Ctx {
        arm,
        draw,
        coll: &coll,
        grid: &grid,
        seed: opts.seed,
        o: grid.orientations(),
        n,
        pass,
        subtree,
        reached: &reached,
        tries: &tries,
        dir_nbrs,
        dir_half: super::boxik::inscribed_radius(grid.lattice().directions()),
        nbr_roll,
        planes: CellPlanes::new(grid.lattice().directions()),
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
    let mut at = 0u64; // work units of the initial sampler done
    let mut next = match explicit {
        Some(e) => first.min(e),
        None => first,
    };
    let mut converged = false;
    // Completion phase state.
    let mut frontier_from: Option<u64> = None;
    let mut queue: VecDeque<Seed> = VecDeque::new();
    let mut round: Vec<Seed> = Vec::new();
    let mut seeds_done = 0u64;
    let mut frontier_samples = 0u64;
    let mut uniform_samples = 0u64;
    loop {
        progress(BuildEvent::Stage {
            from: at * unit_samples,
            to: next * unit_samples,
        });
        // With a completion phase, every new bin's sample of least key becomes a seed.
        if opts.frontier.is_some() && at > 0 {
            mark_reached(&accs, &reached);
        }
        for a in accs.iter_mut() {
            a.collect = opts.frontier.is_some();
            a.uniform = true;
        }
        // Work units of this stage: stratified = (pass, first-joint value); random = chunks.
        let (u0, u1) = match opts.sampler {
            Sampler::Stratified => (at * ctx.n[0] as u64, next * ctx.n[0] as u64),
            Sampler::Random => (at / CHUNK, next.div_ceil(CHUNK)),
        };
        let end_sample = next;
        let before = done.load(Ordering::Relaxed);
        run_units(
            &ctx,
            &mut accs,
            &done,
            progress,
            u1 - u0,
            |acc, u| match opts.sampler {
                Sampler::Stratified => acc.stratified_unit(&ctx, u0 + u),
                Sampler::Random => acc.random_unit(&ctx, u0 + u, end_sample),
            },
        );
        uniform_samples += done.load(Ordering::Relaxed) - before;
        at = next;
        if let Some(fr) = &opts.frontier {
            mark_reached(&accs, &reached);
            // Seeds in the order of `Ctx::seed_key` (fixed by the bins alone; bin order, local in
            // memory, unless the draws are mirrored).
            queue.extend(take_new_bins(&ctx, &mut accs));
            if at * unit_samples >= fr.after {
                frontier_from.get_or_insert(done.load(Ordering::Relaxed));
                // Complete: rounds of IK steps from the seeds until no new bin turns up.
                for a in accs.iter_mut() {
                    a.uniform = false;
                }
                while !queue.is_empty() {
                    let before = done.load(Ordering::Relaxed);
                    let n = queue.len().min(fr.round_seeds);
                    round.clear();
                    round.extend(queue.drain(..n));
                    let first_seed = seeds_done;
                    let units = round.len().div_ceil(SEED_CHUNK) as u64;
                    run_units(&ctx, &mut accs, &done, progress, units, |acc, u| {
                        let a = u as usize * SEED_CHUNK;
                        let b = (a + SEED_CHUNK).min(round.len());
                        acc.frontier_unit(&ctx, fr, &round[a..b], first_seed + a as u64);
                    });
                    seeds_done += n as u64;
                    frontier_samples += done.load(Ordering::Relaxed) - before;
                    accs.par_iter_mut().for_each(|a| {
                        for &b in &a.attempted {
                            // Saturating (a bin may be attempted by many seeds of one round),
                            // and the same whichever thread adds first.
                            let _ = tries[b as usize].fetch_update(
                                Ordering::Relaxed,
                                Ordering::Relaxed,
                                |t| t.checked_add(1),
                            );
                        }
                        a.attempted.clear();
                    });
                    for sd in take_new_bins(&ctx, &mut accs) {
                        reached[sd.bin as usize / 64]
                            .fetch_or(1 << (sd.bin % 64), Ordering::Relaxed);
                        queue.push_back(sd);
                    }
                }
                for t in tries.iter() {
                    t.store(0, Ordering::Relaxed);
                }
            }
        }
        let (bins, voxels) = union_counts(&accs);
        let point = ConvergencePoint {
            samples: done.load(Ordering::Relaxed),
            uniform_samples,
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
                // Double the total: as many new uniform samples as all configurations so far
                // (their completion adds more, so a stage at least doubles the count).
                let total = done.load(Ordering::Relaxed);
                next = (at + total.div_ceil(unit_samples).max(at)).min(max_units);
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
        mirrored_draws: opts.mirrored_draws,
        samples: acc.samples,
        collision_free: acc.free,
        converged,
        growth_threshold: opts.growth_threshold,
        convergence: curve.clone(),
        frontier: opts.frontier.clone().filter(|_| frontier_from.is_some()),
        frontier_from,
        reachable_bins: 0,
        reachable_voxels: 0,
        build_seconds: 0.0,
        built_by: format!("trocar {}", env!("CARGO_PKG_VERSION")),
        build_revision: Some(BUILD_REVISION),
        settings_key: Some(opts.settings_key()),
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
        frontier_from,
        frontier_samples,
        uniform_samples,
        frontier_seeds: seeds_done,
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
        if voxel_reached(acc, v) {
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
    let mut voxel_bits: Vec<u64> = Vec::new();
    let mut bin_counts: Vec<u8> = Vec::new();
    let mut reps: Vec<u16> = Vec::new();
    for nv in 0..bbox.count() as u32 {
        let c = out.voxel_coords(nv);
        let v = grid
            .voxel_number(c)
            .expect("the cropped box lies in the build box") as usize;
        if !voxel_reached(acc, v) {
            continue;
        }
        voxel_index[nv as usize] = voxel_coords.len() as u32;
        voxel_coords.push(nv);
        voxel_counts.push(acc.vox[v].max(1));
        let row = &acc.counts[v * o..(v + 1) * o];
        let mut bits = vec![0u64; words];
        for (ori, &n) in row.iter().enumerate() {
            let k = v * o + ori;
            let marked = acc
                .marks
                .get(k / 64)
                .is_some_and(|m| m >> (k % 64) & 1 == 1);
            let n = if n == 0 && marked { 1 } else { n };
            if n > 0 {
                bits[ori / 64] |= 1 << (ori % 64);
                bin_counts.push(n);
            }
        }
        voxel_bits.extend_from_slice(&bits);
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
        &voxel_bits,
        &super::map::pack_counts(&bin_counts),
        &reps,
        &inverse_bits,
        &inverse_rot,
        &directions,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Maps stored before `diagonal_rolls` existed were built with the diagonals: their metadata
    /// must read as such, while new builds default to face neighbours only.
    #[test]
    fn frontier_without_the_diagonal_field_reads_as_diagonals_on() {
        let mut old = serde_json::to_value(Frontier::default()).unwrap();
        assert_eq!(old["diagonal_rolls"], false);
        old.as_object_mut().unwrap().remove("diagonal_rolls");
        let read: Frontier = serde_json::from_value(old).unwrap();
        assert!(read.diagonal_rolls);
        assert_eq!(
            Frontier {
                diagonal_rolls: false,
                ..read
            },
            Frontier::default()
        );
    }

    /// `hold_limits` is not stored when off, so maps built before it keep their settings keys
    /// (and cached files); stored as on, it reads back as on and keys another map.
    #[test]
    fn hold_limits_keeps_the_keys_of_maps_built_before_it() {
        let off = serde_json::to_value(Frontier::default()).unwrap();
        assert!(off.get("hold_limits").is_none(), "{off}");
        // The key of the default options as computed before the option existed (c27494b).
        assert_eq!(BuildOptions::default().settings_key(), "fe788667");
        let on = Frontier {
            hold_limits: true,
            ..Frontier::default()
        };
        let text = serde_json::to_value(&on).unwrap();
        assert_eq!(text["hold_limits"], true);
        assert_eq!(serde_json::from_value::<Frontier>(text).unwrap(), on);
        let with = BuildOptions {
            frontier: Some(on),
            ..BuildOptions::default()
        };
        assert_ne!(with.settings_key(), BuildOptions::default().settings_key());
        let read: Frontier = serde_json::from_value(off).unwrap();
        assert!(!read.hold_limits);
    }

    /// The keys of earlier revisions as that code computed them (printed by the code of
    /// 9737c3e^, the last of revision 2): the maps cache tells stale files by them.
    #[test]
    fn keys_of_revision_two_are_those_its_code_gave() {
        let d = BuildOptions::default();
        assert_eq!(d.settings_key_at(2), "2c5a2418");
        let samples = BuildOptions {
            samples: Some(1 << 20),
            ..BuildOptions::default()
        };
        assert_eq!(samples.settings_key_at(2), "e2537c9d");
        let uniform = BuildOptions {
            frontier: None,
            ..BuildOptions::default()
        };
        assert_eq!(uniform.settings_key_at(2), "c0c6fbda");
        assert_eq!(d.settings_key_at(BUILD_REVISION), d.settings_key());
    }
}
