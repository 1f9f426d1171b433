//! The reference's score matrix H (eqs. base_ijk, Phi_matrix, H_single): for one arm,
//! H[m, n] = number of (tool-base target i, inverse-map entry j, mount k = n) whose base pose
//! ᵂT_B,ijk = ᵂT_t0,i · (ᴱT_t0,k)⁻¹ · ᴮT_E,j⁻¹ falls in base bin m.
//!
//! **D_B of an SE(3) base pose.** A humanoid base is upright, so a base pose counts in an upright bin
//! (x, y, ψ_b, r): yaw bin b counts when the upright base with yaw ψ_b sees the end-effector target in
//! entry j's orientation bin, D_ori(Rz(ψ_b)ᵀ·ᵂR_E) = o_j, and the base then sits at
//! ᵂp_E − Rz(ψ_b)·c_j (c_j: the centre of j's voxel, so the target falls in bin j exactly). Its
//! relative height r = z_B − h = (ᵂp_E,z at h0 − h0) − c_j,z does not depend on the table height.
//!
//! Two implementations of the same H:
//! - [`vote`] (efficient): for each target i and mount k, ᵂT_E = ᵂT_t0 · (ᴱT_t0,k)⁻¹; for each yaw
//!   bin the EE orientation in B is fixed, so it is one orientation bin o, and only o's reachable
//!   voxels (a row of the inverse map's bitset) are visited;
//! - [`vote_plain`]: the reference's triple loop over (i, j, k) with the full SE(3) inverse-map pose
//!   of every reachable bin j, then D_B. It visits every entry for every (i, k); kept for the
//!   benchmark ratio and as the test oracle of [`vote`].
//!
//! Both run on rayon's threads over the targets, each thread with its own accumulator (sums of
//! integers, so the result does not depend on the thread count).

use super::base_grid::{BaseGrid, NONE};
use super::mount::MountSet;
use super::{rz_t_mul, ArmModel};
use crate::geometry::mirror_y;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rayon::prelude::*;

/// H ∈ ℕ^{N_B × N_ori}, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScoreMatrix {
    pub n_b: usize,
    pub n_ori: usize,
    pub data: Vec<u32>,
}

impl ScoreMatrix {
    pub fn zeros(n_b: usize, n_ori: usize) -> ScoreMatrix {
        ScoreMatrix {
            n_b,
            n_ori,
            data: vec![0; n_b * n_ori],
        }
    }

    #[inline]
    pub fn get(&self, m: usize, n: usize) -> u32 {
        self.data[m * self.n_ori + n]
    }

    pub fn row(&self, m: usize) -> &[u32] {
        &self.data[m * self.n_ori..(m + 1) * self.n_ori]
    }

    /// Σ H (the number of votes cast inside the base bins).
    pub fn total(&self) -> u64 {
        self.data.iter().map(|&v| v as u64).sum()
    }

    fn add(&mut self, o: &ScoreMatrix) {
        for (a, b) in self.data.iter_mut().zip(&o.data) {
            *a = a.saturating_add(*b);
        }
    }
}

/// One arm's vote problem: its tool-base targets (world, at table height `h0`) with their vote
/// weights, the mounts, the bins.
#[derive(Clone, Copy)]
pub struct VoteInput<'a> {
    pub arm: &'a ArmModel,
    pub world_from_t0: &'a [Isometry3<f64>],
    /// Vote of each tool-base target (Φ is one-hot × weight); see [`Weighting`].
    pub weights: &'a [u32],
    pub h0: f64,
    pub mounts: &'a MountSet,
    pub grid: &'a BaseGrid,
}

/// How much a tool-base target votes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Weighting {
    /// Every tool-base target votes 1 (eq. H_single literally: i runs over S*_t0, so a tip target
    /// with many RCM-compliant tool-base poses — a wristed tool's free roll — outvotes a rigid
    /// endoscope's single pose).
    Candidates,
    /// Each tip target votes [`TARGET_VOTE`] in all, shared equally by its tool-base targets, so
    /// every port weighs the same (default).
    #[default]
    Targets,
}

/// Total vote of one tip target under [`Weighting::Targets`] (divisible by 1..=10 and 12).
pub const TARGET_VOTE: u32 = 2520;

/// The voting tool-base poses of a port and their weights: every candidate of every target, or at
/// most `per_target` evenly spaced candidates of each (0: all).
pub fn voters(
    targets: &super::targets::PortTargets,
    w: Weighting,
    per_target: usize,
) -> (Vec<Isometry3<f64>>, Vec<u32>) {
    let (mut poses, mut out) = (Vec::new(), Vec::new());
    for t in &targets.targets {
        let all = t.world_from_t0.len();
        let n = if per_target > 0 {
            all.min(per_target)
        } else {
            all
        };
        let v = match w {
            Weighting::Candidates => 1,
            Weighting::Targets => (TARGET_VOTE / n.max(1) as u32).max(1),
        };
        for j in 0..n {
            poses.push(t.world_from_t0[j * all / n]);
            out.push(v);
        }
    }
    (poses, out)
}

/// Per-(i, k) data shared by both implementations: ᵂp_E, ᵂR_E and the orientation bin of each yaw.
struct Pose {
    p: Vector3<f64>,
    r: Matrix3<f64>,
}

fn ee_pose(t0: &Isometry3<f64>, t0_from_ee: &Isometry3<f64>) -> Pose {
    let we = t0 * t0_from_ee;
    Pose {
        p: we.translation.vector,
        r: *we.rotation.to_rotation_matrix().matrix(),
    }
}

/// Yaw (sin, cos) table of the grid.
fn yaw_table(grid: &BaseGrid) -> Vec<(f64, f64)> {
    grid.yaws.iter().map(|y| y.sin_cos()).collect()
}

/// Cast one vote at base position ᵂp_E − Rz(ψ_b)·c (cell, relative height) for mount n.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn cast(
    acc: &mut [u32],
    grid: &BaseGrid,
    n_ori: usize,
    n: usize,
    b: usize,
    (s, c): (f64, f64),
    p: &Vector3<f64>,
    a: f64,
    v: &[f64; 3],
    w: u32,
) {
    let bx = p.x - (c * v[0] - s * v[1]);
    let by = p.y - (s * v[0] + c * v[1]);
    let Some(k) = grid.rel_bin(a - v[2]) else {
        return;
    };
    let Some((ix, iy)) = grid.xy_cell(bx, by) else {
        return;
    };
    let planar = grid.planar_at(ix, iy, b);
    if planar == NONE {
        return;
    }
    let m = grid.join(planar as usize, k);
    let slot = &mut acc[m * n_ori + n];
    *slot = slot.saturating_add(w);
}

/// Split `0..n` into one contiguous range per thread.
fn chunks(n: usize) -> Vec<std::ops::Range<usize>> {
    let t = rayon::current_num_threads().max(1).min(n.max(1));
    (0..t).map(|i| i * n / t..(i + 1) * n / t).collect()
}

fn accumulate(
    input: &VoteInput,
    per_range: impl Fn(std::ops::Range<usize>, &mut ScoreMatrix) + Sync,
) -> ScoreMatrix {
    let (n_b, n_ori) = (input.grid.len(), input.mounts.len());
    let parts: Vec<ScoreMatrix> = chunks(input.world_from_t0.len())
        .into_par_iter()
        .map(|r| {
            let mut h = ScoreMatrix::zeros(n_b, n_ori);
            per_range(r, &mut h);
            h
        })
        .collect();
    let mut out = ScoreMatrix::zeros(n_b, n_ori);
    for p in &parts {
        out.add(p);
    }
    out
}

/// The reachable voxels of every orientation bin of a map as z-runs: maximal columns of voxels with
/// the same (x, y) and consecutive z, so the efficient vote does the planar work once per run.
///
/// With a pool factor f > 1 the voxels are first pooled into cubes of f³ map voxels (a pooled voxel
/// votes with the number of its reachable map voxels, at its centre): an approximation that moves a
/// vote by less than f/2 voxels, for f² fewer runs and f³ fewer voxels. f = 1 is exact.
#[derive(Debug, Clone)]
pub struct RunTable {
    /// Orientation o's runs are `offsets[o]..offsets[o + 1]`.
    offsets: Vec<u32>,
    runs: Vec<Run>,
    /// Weight of each (pooled) voxel of every run, run-major.
    weights: Vec<u8>,
    /// Edge of a (pooled) voxel (m).
    edge: f64,
    pub pool: u32,
}

/// A run of (pooled) voxels at lattice column (ix, iy) with z indices iz..iz + len (12 bytes: the
/// vote streams the runs of one orientation per (target, mount, yaw)).
#[derive(Debug, Clone, Copy)]
struct Run {
    ix: i16,
    iy: i16,
    iz: i16,
    len: u16,
    /// Index of the run's first weight.
    w: u32,
}

impl Run {
    #[inline(always)]
    fn xy(&self, edge: f64) -> (f64, f64) {
        ((self.ix as f64 + 0.5) * edge, (self.iy as f64 + 0.5) * edge)
    }
}

impl RunTable {
    /// Runs of every orientation of `map` with pool factor `pool` (≥ 1). Orientations are done in
    /// parallel, each with a dense count array over the pooled voxel box.
    pub fn new(map: &crate::capmap::CapabilityMap, pool: u32) -> RunTable {
        let pool = pool.max(1);
        let grid = map.grid();
        let edge = grid.params.voxel * pool as f64;
        let f = pool as i32;
        let bbox = map.meta().bbox;
        let lo: [i32; 3] = std::array::from_fn(|a| bbox.lo[a].div_euclid(f));
        let hi: [i32; 3] =
            std::array::from_fn(|a| (bbox.lo[a] + bbox.dims[a] as i32 - 1).div_euclid(f));
        let dims: [usize; 3] = std::array::from_fn(|a| (hi[a] - lo[a] + 1) as usize);
        // Pooled cell of every compact voxel (dense index), computed once.
        let cell_of: Vec<u32> = (0..map.reachable_voxel_count())
            .map(|c| {
                let v = grid.voxel_coords(map.compact_voxel(c));
                let p: [usize; 3] = std::array::from_fn(|a| (v[a].div_euclid(f) - lo[a]) as usize);
                ((p[0] * dims[1] + p[1]) * dims[2] + p[2]) as u32
            })
            .collect();
        let inv = map.inverse();
        let per: Vec<(Vec<Run>, Vec<u8>)> = (0..grid.orientations() as u32)
            .into_par_iter()
            .map_init(
                || (vec![0u8; dims[0] * dims[1] * dims[2]], Vec::<u32>::new()),
                |(counts, touched), o| {
                    touched.clear();
                    for c in inv.group(o).compact_voxels() {
                        let k = cell_of[c] as usize;
                        if counts[k] == 0 {
                            touched.push(k as u32);
                        }
                        counts[k] = counts[k].saturating_add(1);
                    }
                    touched.sort_unstable();
                    let mut runs = Vec::new();
                    let mut weights = Vec::new();
                    let mut i = 0;
                    while i < touched.len() {
                        let start = touched[i] as usize;
                        let mut len = 1;
                        // Consecutive dense indices within one column are consecutive z.
                        while i + len < touched.len()
                            && touched[i + len] as usize == start + len
                            && !(start + len).is_multiple_of(dims[2])
                            && len < u16::MAX as usize
                        {
                            len += 1;
                        }
                        let z = start % dims[2];
                        let y = (start / dims[2]) % dims[1];
                        let x = start / (dims[2] * dims[1]);
                        runs.push(Run {
                            ix: (x as i32 + lo[0]) as i16,
                            iy: (y as i32 + lo[1]) as i16,
                            iz: (z as i32 + lo[2]) as i16,
                            len: len as u16,
                            w: weights.len() as u32,
                        });
                        for c in &mut counts[start..start + len] {
                            weights.push(*c);
                            *c = 0;
                        }
                        i += len;
                    }
                    (runs, weights)
                },
            )
            .collect();
        let mut offsets = vec![0u32];
        let mut runs = Vec::new();
        let mut weights = Vec::new();
        for (r, w) in per {
            let base = weights.len() as u32;
            runs.extend(r.into_iter().map(|mut x| {
                x.w += base;
                x
            }));
            weights.extend(w);
            offsets.push(runs.len() as u32);
        }
        RunTable {
            offsets,
            runs,
            weights,
            edge,
            pool,
        }
    }

    /// Number of runs (all orientations).
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// Runs of orientation o.
    pub fn runs_of(&self, o: usize) -> usize {
        (self.offsets[o + 1] - self.offsets[o]) as usize
    }
}

/// H of one arm, efficient form (see the module docs): per (target, mount, yaw bin) one orientation
/// bin, whose reachable voxels are visited run by run. Exact (equal to [`vote_plain`]).
pub fn vote(input: &VoteInput) -> ScoreMatrix {
    vote_with(input, &input.arm.runs(1))
}

/// [`vote`] over a given run table (pooled tables approximate H; see [`RunTable`]).
pub fn vote_with(input: &VoteInput, table: &RunTable) -> ScoreMatrix {
    let arm = input.arm;
    let grid = input.grid;
    let yaws = yaw_table(grid);
    let n_ori = input.mounts.len();
    let n_b = grid.len();
    let ysign = if arm.mirrored { -1.0 } else { 1.0 };
    let t0_from_ee: Vec<Isometry3<f64>> = input.mounts.t0_from_ee();
    let n_rel = grid.n_rel;
    let inv_dh = 1.0 / grid.dh;
    // Pooled voxels as tall as a height step (and not the exact table): one bin per voxel.
    let unit_steps = table.pool > 1 && (table.edge * inv_dh - 1.0).abs() < 1e-9;
    let parts: Vec<Vec<u32>> = chunks(input.world_from_t0.len())
        .into_par_iter()
        .map(|range| {
            // Mount-major accumulator: one mount's slab stays in cache while its votes land.
            let mut acc = vec![0u32; n_ori * n_b];
            for i in range {
                let t0 = &input.world_from_t0[i];
                let w = input.weights[i];
                for (n, te) in t0_from_ee.iter().enumerate() {
                    let pose = ee_pose(t0, te);
                    let a = pose.p.z - input.h0;
                    let slab = &mut acc[n * n_b..(n + 1) * n_b];
                    for (b, &(s, c)) in yaws.iter().enumerate() {
                        let o = arm.orientation_bin(&rz_t_mul(s, c, &pose.r)) as usize;
                        let runs =
                            &table.runs[table.offsets[o] as usize..table.offsets[o + 1] as usize];
                        for r in runs {
                            let (rx, ry) = r.xy(table.edge);
                            let vy = ysign * ry;
                            let bx = pose.p.x - (c * rx - s * vy);
                            let by = pose.p.y - (s * rx + c * vy);
                            let Some((ix, iy)) = grid.xy_cell(bx, by) else {
                                continue;
                            };
                            let planar = grid.planar_at(ix, iy, b);
                            if planar == NONE {
                                continue;
                            }
                            let row = planar as usize * n_rel;
                            let ws = &table.weights[r.w as usize..r.w as usize + r.len as usize];
                            if unit_steps {
                                // One relative-height bin per (pooled) voxel: a contiguous range.
                                let vz = (r.iz as f64 + 0.5) * table.edge;
                                let ws = &ws[..r.len as usize];
                                let k0 = ((grid.rel0 - (a - vz)) * inv_dh + 0.5).floor() as i64;
                                let j0 = (-k0).max(0) as usize;
                                let j1 = ((n_rel as i64 - k0).max(0) as usize).min(ws.len());
                                for j in j0..j1 {
                                    let slot = &mut slab[row + (k0 + j as i64) as usize];
                                    *slot = slot.saturating_add(w * ws[j] as u32);
                                }
                            } else {
                                for (j, &vw) in ws.iter().enumerate() {
                                    let vz = ((r.iz as i32 + j as i32) as f64 + 0.5) * table.edge;
                                    if let Some(k) = grid.rel_bin(a - vz) {
                                        let slot = &mut slab[row + k];
                                        *slot = slot.saturating_add(w * vw as u32);
                                    }
                                }
                            }
                        }
                    }
                }
            }
            acc
        })
        .collect();
    let mut out = ScoreMatrix::zeros(n_b, n_ori);
    for acc in &parts {
        for n in 0..n_ori {
            let slab = &acc[n * n_b..(n + 1) * n_b];
            for (m, &v) in slab.iter().enumerate() {
                if v > 0 {
                    let d = &mut out.data[m * n_ori + n];
                    *d = d.saturating_add(v);
                }
            }
        }
    }
    out
}

/// One full SE(3) inverse-map entry of this arm: ᴱT_B at the bin centre, its orientation bin and
/// voxel centre c_j (this arm's frame).
struct Entry {
    ee_from_base: Isometry3<f64>,
    orientation: u32,
    centre: Point3<f64>,
}

fn entries(arm: &ArmModel) -> Vec<Entry> {
    let map = &arm.map;
    let grid = map.grid();
    map.inverse()
        .iter()
        .map(|e| {
            let base_from_ee = grid.center(e.bin);
            let base_from_ee = if arm.mirrored {
                mirror_y(&base_from_ee)
            } else {
                base_from_ee
            };
            Entry {
                ee_from_base: base_from_ee.inverse(),
                orientation: e.bin.orientation,
                centre: Point3::from(base_from_ee.translation.vector),
            }
        })
        .collect()
}

/// H of one arm, the reference's plain triple loop over (i, j, k) (see the module docs).
pub fn vote_plain(input: &VoteInput) -> ScoreMatrix {
    let arm = input.arm;
    let grid = input.grid;
    let yaws = yaw_table(grid);
    let n_ori = input.mounts.len();
    let entries = entries(arm);
    let t0_from_ee: Vec<Isometry3<f64>> = input.mounts.t0_from_ee();
    accumulate(input, |range, h| {
        let mut obins = vec![0u32; yaws.len()];
        for i in range {
            let t0 = &input.world_from_t0[i];
            let w = input.weights[i];
            for (n, te) in t0_from_ee.iter().enumerate() {
                let world_from_ee = t0 * te;
                let pose = ee_pose(t0, te);
                for (b, &(s, c)) in yaws.iter().enumerate() {
                    obins[b] = arm.orientation_bin(&rz_t_mul(s, c, &pose.r));
                }
                for e in &entries {
                    // eq. base_ijk: ᵂT_B,ijk = ᵂT_t0,i · (ᴱT_t0,k)⁻¹ · ᴮT_E,j⁻¹.
                    let world_from_base = world_from_ee * e.ee_from_base;
                    // D_B: the EE position this base pose implies, then the upright projections.
                    let p = (world_from_base * e.centre).coords;
                    let a = p.z - input.h0;
                    let v = [e.centre.x, e.centre.y, e.centre.z];
                    for (b, &sc) in yaws.iter().enumerate() {
                        if obins[b] == e.orientation {
                            cast(&mut h.data, grid, n_ori, n, b, sc, &p, a, &v, w);
                        }
                    }
                }
            }
        }
    })
}

/// Runs the efficient form visits with `table` (Σ over i, k, b of the runs of o), for benchmarks.
pub fn run_work(input: &VoteInput, table: &RunTable) -> u64 {
    let arm = input.arm;
    let yaws = yaw_table(input.grid);
    let mut total = 0u64;
    for t0 in input.world_from_t0 {
        for m in &input.mounts.mounts {
            let pose = ee_pose(t0, &m.t0_from_ee());
            for &(s, c) in &yaws {
                total +=
                    table.runs_of(arm.orientation_bin(&rz_t_mul(s, c, &pose.r)) as usize) as u64;
            }
        }
    }
    total
}
