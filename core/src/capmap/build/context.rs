//! The immutable context the build's workers share: the arm, the draws, the grid, the stratified
//! pass layout, the completion's neighbour tables and the bins reached before the current round.

use super::super::boxik::{self, CellPlanes};
use super::super::grid::{Bin, Grid};
use super::super::CapmapError;
use super::options::{BuildOptions, Sampler};
use super::sample::stratified_counts;
use super::MAX_TRIES;
use crate::kinematics::{ArmChain, SelfCollision};
use crate::robot::{Robot, Side};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

/// Lattice neighbours of a direction the completion tries at most.
pub(super) const MAX_DIR_NBRS: usize = 16;
/// Seed keys of mirrored draws (see `Ctx::seed_key`): bits per voxel coordinate (offset by
/// `KEY_OFFSET`) and for the orientation.
const KEY_AXIS_BITS: u32 = 12;
const KEY_OFFSET: i32 = 1 << (KEY_AXIS_BITS - 1);
const KEY_ORIENTATION_BITS: u32 = 64 - 3 * KEY_AXIS_BITS;

/// Immutable build context shared by the workers.
pub(super) struct Ctx<'a> {
    pub(super) arm: &'a ArmChain,
    /// The joint intervals the initial sampler draws from: this arm's, or (mirrored draws) the
    /// other arm's with the signs that reflect a draw into this arm.
    pub(super) draw: Draw,
    pub(super) coll: &'a SelfCollision,
    pub(super) grid: &'a Grid,
    pub(super) seed: u64,
    /// Orientations per voxel.
    pub(super) o: usize,
    /// Stratified: points per joint, pass size, samples per unit (first-joint value).
    pub(super) n: Vec<usize>,
    pub(super) pass: u64,
    pub(super) subtree: Vec<u64>,
    /// Bins reached before the current round (bitset; empty without a frontier phase). Written
    /// only between rounds.
    pub(super) reached: &'a [AtomicU64],
    /// Attempts of the completion phase at each unreached bin in this stage (written only between
    /// rounds): a bin gets at most `MAX_TRIES` attempts per stage, from different seeds.
    pub(super) tries: &'a [AtomicU8],
    /// Lattice neighbours of each direction, and the direction cells' inscribed radius.
    pub(super) dir_nbrs: Vec<Vec<u16>>,
    pub(super) dir_half: f64,
    /// `nbr_roll[o * D + j]`: the roll bin, about the `j`-th neighbour direction of orientation
    /// bin `o`'s direction, of `o`'s centre rotation (D = neighbours per direction).
    pub(super) nbr_roll: Vec<u16>,
    /// The direction cells' planes (the completion's targets are the bins' exact shapes).
    pub(super) planes: CellPlanes,
}

/// What a [`Ctx`] is made of besides the options.
pub(super) struct Parts<'a> {
    pub(super) arm: &'a ArmChain,
    pub(super) draw: Draw,
    pub(super) coll: &'a SelfCollision,
    pub(super) grid: &'a Grid,
    pub(super) reached: &'a [AtomicU64],
    pub(super) tries: &'a [AtomicU8],
}

impl<'a> Ctx<'a> {
    /// The context of a build with `opts` (the stratified pass layout, the completion's tables).
    pub(super) fn new(parts: Parts<'a>, opts: &BuildOptions) -> Ctx<'a> {
        let Parts {
            arm,
            draw,
            coll,
            grid,
            reached,
            tries,
        } = parts;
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
        let dir_nbrs = direction_neighbours(grid, opts);
        let nbr_roll = neighbour_rolls(grid, &dir_nbrs);
        Ctx {
            arm,
            draw,
            coll,
            grid,
            seed: opts.seed,
            o: grid.orientations(),
            n,
            pass,
            subtree,
            reached,
            tries,
            dir_nbrs,
            dir_half: boxik::inscribed_radius(grid.lattice().directions()),
            nbr_roll,
            planes: CellPlanes::new(grid.lattice().directions()),
        }
    }

    /// Mirrored draws: the completion also takes its seeds and their neighbours in the order of
    /// their mirror images, so that it follows the other arm's build step for step.
    #[inline]
    pub(super) fn mirrored(&self) -> bool {
        self.draw.sign.is_some()
    }

    /// The completion takes new bins in the order of this key: the bin index or, with mirrored
    /// draws, the (x, y, z, orientation) order of the bin's mirror image — the order the other
    /// arm's build takes the corresponding bins in.
    pub(super) fn seed_key(&self, bin: u64) -> u64 {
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
    pub(super) fn seed_bin(&self, key: u64) -> u64 {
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
    pub(super) fn was_reached(&self, bin: usize) -> bool {
        self.reached[bin / 64].load(Ordering::Relaxed) >> (bin % 64) & 1 == 1
    }

    #[inline]
    pub(super) fn tried_out(&self, bin: usize) -> bool {
        self.tries[bin].load(Ordering::Relaxed) >= MAX_TRIES
    }

    /// Prefetch what [`Self::was_reached`] and [`Self::tried_out`] read for `bin`.
    #[inline]
    pub(super) fn prefetch(&self, bin: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: prefetch is a hint; the addresses are in bounds.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(self.reached.as_ptr().add(bin / 64) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(self.tries.as_ptr().add(bin) as *const i8);
        }
    }
}

/// Refuse mirrored draws on a grid too large for [`Ctx::seed_key`].
pub(super) fn check_mirror_keys(grid: &Grid) -> Result<(), CapmapError> {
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
    Ok(())
}

/// The joint intervals the initial sampler draws from, and the signs that take a draw into the
/// built arm's joint space.
pub(super) struct Draw {
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    /// None: this arm's own draws.
    pub(super) sign: Option<Vec<f64>>,
}

impl Draw {
    /// Draws of `side`'s own joints, or (`mirrored`) of the other arm's reflected into `side`'s.
    pub(super) fn new(robot: &Robot, side: Side, mirrored: bool) -> Result<Draw, CapmapError> {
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
    pub(super) fn at(&self, arm: &ArmChain, j: usize, u: f64) -> f64 {
        self.to_arm(arm, j, self.lower[j] + (self.upper[j] - self.lower[j]) * u)
    }

    /// A drawn value `v` of joint `j` in `arm`'s joint space: reflected, and clamped into the
    /// limits (a reflected draw may round outside them by an ulp).
    #[inline]
    pub(super) fn to_arm(&self, arm: &ArmChain, j: usize, v: f64) -> f64 {
        match &self.sign {
            None => v,
            Some(s) => (s[j] * v).clamp(arm.lower[j], arm.upper[j]),
        }
    }
}

/// The lattice neighbours of each direction the completion tries; with mirrored draws in the
/// order of the mirror image's neighbours (the lattice is mirror-symmetric, but ties in
/// distance are broken by index).
fn direction_neighbours(grid: &Grid, opts: &BuildOptions) -> Vec<Vec<u16>> {
    let dir_nbrs = boxik::direction_neighbours(
        grid.lattice().directions(),
        opts.frontier
            .as_ref()
            .map_or(0, |f| f.direction_neighbours)
            .min(MAX_DIR_NBRS)
            .min(grid.params.directions as usize - 1),
    );
    if !opts.mirrored_draws {
        return dir_nbrs;
    }
    let l = grid.lattice();
    (0..dir_nbrs.len())
        .map(|k| {
            dir_nbrs[l.mirror(k)]
                .iter()
                .map(|&j| l.mirror(j as usize) as u16)
                .collect()
        })
        .collect()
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
