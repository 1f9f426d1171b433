//! The 5D bin grid of a capability map and its discretization operator D (reference Sec. III-B).
//!
//! A bin is (voxel, approach direction, roll):
//! - **voxel**: a cube of edge `voxel` on the lattice anchored at the base origin (voxel `(i, j, l)`
//!   spans `[i, i+1) × [j, j+1) × [l, l+1)` times the edge), restricted to a box of voxels;
//! - **approach direction**: the nearest point of the [`DirectionLattice`] to the x axis of E (the
//!   tool shaft runs along t0's x axis and the mount is near identity, so E's x axis is the
//!   approach direction of the tool);
//! - **roll**: the rotation of E about its x axis, measured relative to a reference frame of the
//!   lattice direction `d_k`: `y_ref = normalize(e_y − (e_y·d_k) d_k)` (the base y axis projected
//!   onto the plane ⊥ d_k), `z_ref = d_k × y_ref`. E's y axis is first carried to that plane by the
//!   minimal rotation taking E's x axis onto `d_k` (parallel transport), then
//!   `roll = atan2(y·z_ref, y·y_ref) ∈ [−π, π)` is split into `rolls` equal bins.
//!
//! With this choice D commutes with the mirror S = diag(1, −1, 1): voxel `(i, j, l)` ↔
//! `(i, −j−1, l)`, direction `k` ↔ [`DirectionLattice::mirror`]`(k)`, roll bin `r` ↔ `rolls−1−r`.
//!
//! Bin index: `k = voxel · (directions · rolls) + direction · rolls + roll`, voxels numbered
//! `(x · dims_y + y) · dims_z + z` within the box.

use super::direction::DirectionLattice;
use super::CapmapError;
use crate::kinematics::{ArmChain, Frame};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::Arc;

/// Resolution of a capability map. Defaults: the reference's 2 cm × 100 directions × 12 rolls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridParams {
    /// Voxel edge (m).
    pub voxel: f64,
    /// Approach directions (lattice points).
    pub directions: u32,
    /// Roll bins about the approach direction.
    pub rolls: u32,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            voxel: 0.02,
            directions: 100,
            rolls: 12,
        }
    }
}

impl GridParams {
    /// Refuse sizes that cannot make a grid.
    pub fn validate(&self) -> Result<(), CapmapError> {
        let bad = |m: String| Err(CapmapError::BadGrid(m));
        if !(self.voxel.is_finite() && self.voxel >= 1e-3 && self.voxel <= 1.0) {
            return bad(format!("voxel edge {} m is outside [0.001, 1]", self.voxel));
        }
        if !(1..=4096).contains(&self.directions) {
            return bad(format!(
                "{} directions is outside 1..=4096",
                self.directions
            ));
        }
        if !(1..=360).contains(&self.rolls) {
            return bad(format!("{} roll bins is outside 1..=360", self.rolls));
        }
        Ok(())
    }

    /// Orientation bins per voxel.
    pub fn orientations(&self) -> usize {
        self.directions as usize * self.rolls as usize
    }

    /// Short text key (cache file names).
    pub fn key(&self) -> String {
        format!(
            "v{}mm-d{}-r{}",
            (self.voxel * 1e4).round() / 10.0,
            self.directions,
            self.rolls
        )
    }
}

impl std::fmt::Display for GridParams {
    /// `0.02 m voxels × 100 directions × 12 rolls`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} m voxels × {} directions × {} rolls",
            self.voxel, self.directions, self.rolls
        )
    }
}

/// A box of voxels in integer voxel coordinates of the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct VoxelBox {
    /// Integer coordinates of the first voxel.
    pub lo: [i32; 3],
    /// Voxels along x, y, z.
    pub dims: [u32; 3],
}

impl VoxelBox {
    pub fn count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }
}

/// One bin of the 5D grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Bin {
    /// Voxel number within the box.
    pub voxel: u32,
    /// `direction · rolls + roll`.
    pub orientation: u32,
}

/// The grid of one map: resolution, box, lattice, roll reference frames.
#[derive(Debug, Clone)]
pub struct Grid {
    pub params: GridParams,
    pub bbox: VoxelBox,
    lattice: Arc<DirectionLattice>,
    /// (y_ref, z_ref) per lattice direction.
    refs: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Centre rotation of every orientation bin (see [`Self::orientation_matrix`]).
    rots: Arc<[Matrix3<f64>]>,
    inv_voxel: f64,
    roll_width: f64,
    inv_roll_width: f64,
}

/// `x.floor()` for |x| < 2⁶³ and NaN without a libm call (baseline x86-64 has no rounding
/// instruction); beyond that range a finite value of the same sign.
#[inline]
pub(crate) fn fast_floor(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// atan2 within 2e-6 rad (an 11th-degree odd minimax polynomial on [0, 1] and octant reduction).
#[inline]
pub(crate) fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return y.atan2(x);
    }
    let a = lo / hi;
    let s = a * a;
    let p = ((((-0.011_721_20 * s + 0.052_653_32) * s - 0.116_432_87) * s + 0.193_543_46) * s
        - 0.332_623_47)
        * s
        + 0.999_977_26;
    let mut r = p * a;
    if ay > ax {
        r = std::f64::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// Roll reference frame (y_ref, z_ref) of a unit direction `d`.
fn reference(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let y = Vector3::y() - d * d.y;
    let y = if y.norm() > 1e-9 {
        y.normalize()
    } else {
        // d = ±y exactly (not on the lattice, which has no point at the poles): any perpendicular.
        Vector3::z().cross(d).normalize()
    };
    (y, d.cross(&y))
}

impl Grid {
    /// A grid of `params` over `bbox`.
    pub fn new(params: GridParams, bbox: VoxelBox) -> Result<Grid, CapmapError> {
        params.validate()?;
        if bbox.dims.contains(&0) {
            return Err(CapmapError::BadGrid(format!(
                "empty voxel box {:?}",
                bbox.dims
            )));
        }
        let bins = bbox.count() as u128 * params.orientations() as u128;
        if bins > u64::MAX as u128 / 2 || bbox.count() > u32::MAX as usize / 2 {
            return Err(CapmapError::BadGrid(format!(
                "grid too large ({bins} bins)"
            )));
        }
        let lattice = Arc::new(DirectionLattice::new(params.directions as usize));
        let refs: Vec<_> = lattice.directions().iter().map(reference).collect();
        let roll_width = 2.0 * PI / params.rolls as f64;
        let rots = (0..params.orientations() as u32)
            .map(|o| {
                let (k, r) = (o / params.rolls, o % params.rolls);
                let d = lattice.direction(k as usize);
                let (yr, zr) = &refs[k as usize];
                let (s, c) = (-PI + (r as f64 + 0.5) * roll_width).sin_cos();
                let y = yr * c + zr * s;
                Matrix3::from_columns(&[d, y, d.cross(&y)])
            })
            .collect();
        Ok(Grid {
            params,
            bbox,
            lattice,
            refs,
            rots,
            inv_voxel: 1.0 / params.voxel,
            roll_width,
            inv_roll_width: 1.0 / roll_width,
        })
    }

    /// The box enclosing every pose the arm can reach: the shoulder ± the arm's reach bound, plus
    /// one voxel of margin.
    pub fn box_for_arm(params: &GridParams, arm: &ArmChain) -> VoxelBox {
        let s = arm.shoulder();
        let r = arm.reach_bound();
        let mut lo = [0i32; 3];
        let mut dims = [0u32; 3];
        for a in 0..3 {
            let l = ((s[a] - r) / params.voxel).floor() as i32 - 1;
            let h = ((s[a] + r) / params.voxel).floor() as i32 + 1;
            lo[a] = l;
            dims[a] = (h - l + 1) as u32;
        }
        VoxelBox { lo, dims }
    }

    /// The grid over [`Self::box_for_arm`].
    pub(crate) fn for_arm(params: GridParams, arm: &ArmChain) -> Result<Grid, CapmapError> {
        params.validate()?;
        Grid::new(params, Grid::box_for_arm(&params, arm))
    }

    /// The same resolution over another box (shares the lattice).
    pub(crate) fn with_box(&self, bbox: VoxelBox) -> Grid {
        Grid {
            bbox,
            ..self.clone()
        }
    }

    pub fn lattice(&self) -> &DirectionLattice {
        &self.lattice
    }

    pub fn voxel_count(&self) -> usize {
        self.bbox.count()
    }

    pub fn orientations(&self) -> usize {
        self.params.orientations()
    }

    /// Total bins (voxels × orientations).
    pub fn bin_count(&self) -> u64 {
        self.voxel_count() as u64 * self.orientations() as u64
    }

    /// Linear bin index.
    #[inline]
    pub fn index(&self, b: Bin) -> u64 {
        b.voxel as u64 * self.orientations() as u64 + b.orientation as u64
    }

    /// Bin of a linear index.
    #[inline]
    pub fn bin(&self, k: u64) -> Bin {
        let o = self.orientations() as u64;
        Bin {
            voxel: (k / o) as u32,
            orientation: (k % o) as u32,
        }
    }

    /// (direction, roll) of an orientation number.
    #[inline]
    pub fn split(&self, orientation: u32) -> (u32, u32) {
        (
            orientation / self.params.rolls,
            orientation % self.params.rolls,
        )
    }

    /// Voxel of a position, None outside the box.
    #[inline]
    pub(crate) fn voxel_of(&self, p: &Vector3<f64>) -> Option<u32> {
        let mut v = 0u64;
        for a in 0..3 {
            let i = fast_floor(p[a] * self.inv_voxel);
            let l = i - self.bbox.lo[a] as f64;
            // Also rejects NaN.
            if !(l >= 0.0 && l < self.bbox.dims[a] as f64) {
                return None;
            }
            v = v * self.bbox.dims[a] as u64 + l as u64;
        }
        Some(v as u32)
    }

    /// Integer voxel coordinates (base-frame lattice) of voxel number `v`.
    pub fn voxel_coords(&self, v: u32) -> [i32; 3] {
        let [_, dy, dz] = self.bbox.dims;
        let v = v as u64;
        let z = v % dz as u64;
        let y = (v / dz as u64) % dy as u64;
        let x = v / (dz as u64 * dy as u64);
        [
            self.bbox.lo[0] + x as i32,
            self.bbox.lo[1] + y as i32,
            self.bbox.lo[2] + z as i32,
        ]
    }

    /// Voxel number of integer coordinates, None outside the box.
    pub fn voxel_number(&self, c: [i32; 3]) -> Option<u32> {
        let mut v = 0u64;
        for (a, &ca) in c.iter().enumerate() {
            let l = ca as i64 - self.bbox.lo[a] as i64;
            if l < 0 || l >= self.bbox.dims[a] as i64 {
                return None;
            }
            v = v * self.bbox.dims[a] as u64 + l as u64;
        }
        Some(v as u32)
    }

    /// Centre of voxel number `v`.
    pub fn voxel_center(&self, v: u32) -> Vector3<f64> {
        let c = self.voxel_coords(v);
        Vector3::new(
            (c[0] as f64 + 0.5) * self.params.voxel,
            (c[1] as f64 + 0.5) * self.params.voxel,
            (c[2] as f64 + 0.5) * self.params.voxel,
        )
    }

    /// Orientation number of a rotation (columns: E's x, y, z axes in the base frame).
    #[inline]
    pub(crate) fn orientation_of(&self, r: &Matrix3<f64>) -> u32 {
        let x: Vector3<f64> = r.column(0).into();
        let y: Vector3<f64> = r.column(1).into();
        let k = self.lattice.nearest(&x);
        k as u32 * self.params.rolls + self.roll_bin_of(k, &x, &y)
    }

    /// `roll_bin(roll_of(k, x, y))`, with a polynomial arctangent (error < 2e-6 rad) and the exact
    /// one only when that lands within 1e-4 rad of a bin edge: the same bins, without a libm call
    /// per sample.
    #[inline]
    pub(crate) fn roll_bin_of(&self, k: usize, x: &Vector3<f64>, y: &Vector3<f64>) -> u32 {
        let (s, c) = self.roll_sin_cos(k, x, y);
        let u = (fast_atan2(s, c) + PI) * self.inv_roll_width;
        let f = u - fast_floor(u);
        if f * self.roll_width < 1e-4 || (1.0 - f) * self.roll_width < 1e-4 {
            return self.roll_bin(s.atan2(c));
        }
        (u as u32).min(self.params.rolls - 1)
    }

    /// Roll (rad, in [−π, π]) of E's y axis `y` about lattice direction `k`, E's x axis being `x`.
    #[inline]
    pub fn roll_of(&self, k: usize, x: &Vector3<f64>, y: &Vector3<f64>) -> f64 {
        let (s, c) = self.roll_sin_cos(k, x, y);
        s.atan2(c)
    }

    /// [`Self::roll_of`] by the polynomial arctangent (within 2e-6 rad).
    #[inline]
    pub(crate) fn roll_of_fast(&self, k: usize, x: &Vector3<f64>, y: &Vector3<f64>) -> f64 {
        let (s, c) = self.roll_sin_cos(k, x, y);
        fast_atan2(s, c)
    }

    /// The (unnormalized) sine and cosine whose arctangent is [`Self::roll_of`].
    #[inline]
    fn roll_sin_cos(&self, k: usize, x: &Vector3<f64>, y: &Vector3<f64>) -> (f64, f64) {
        let d = self.lattice.direction(k);
        let c = x.dot(&d);
        let yt = if c > -1.0 + 1e-9 {
            // Minimal rotation taking x onto d, applied to y (Rodrigues with w = x × d, |w| = sin),
            // times 1 + c > 0 (the arctangent does not see a positive scale; no division).
            let w = x.cross(&d);
            (y * c + w.cross(y)) * (1.0 + c) + w * w.dot(y)
        } else {
            y - d * y.dot(&d)
        };
        let (yr, zr) = &self.refs[k];
        (yt.dot(zr), yt.dot(yr))
    }

    /// Roll bin of a roll angle in [−π, π].
    #[inline]
    pub fn roll_bin(&self, roll: f64) -> u32 {
        let b = ((roll + PI) * self.inv_roll_width) as u32;
        b.min(self.params.rolls - 1)
    }

    /// Centre roll angle of roll bin `r`.
    pub fn roll_center(&self, r: u32) -> f64 {
        -PI + (r as f64 + 0.5) * self.roll_width
    }

    /// D: the bin of a pose `base_from_ee`, None outside the box.
    ///
    /// ```
    /// use trocar::capmap::{Grid, GridParams, VoxelBox};
    /// let g = Grid::new(GridParams::default(), VoxelBox { lo: [-5, -5, -5], dims: [10, 10, 10] }).unwrap();
    /// let pose = nalgebra::Isometry3::new(nalgebra::Vector3::new(0.031, -0.04, 0.07), nalgebra::Vector3::new(0.3, 1.0, -0.2));
    /// let bin = g.discretize(&pose).unwrap();
    /// assert_eq!(g.discretize(&g.center(bin)), Some(bin)); // D(centre(k)) = k
    /// assert_eq!(g.voxel_coords(bin.voxel), [1, -2, 3]);
    /// ```
    pub fn discretize(&self, base_from_ee: &Isometry3<f64>) -> Option<Bin> {
        self.discretize_frame(&Frame::from_iso(base_from_ee))
    }

    /// D on a [`Frame`] (the FK output).
    #[inline]
    pub(crate) fn discretize_frame(&self, f: &Frame) -> Option<Bin> {
        let voxel = self.voxel_of(&f.p)?;
        Some(Bin {
            voxel,
            orientation: self.orientation_of(&f.r),
        })
    }

    /// Rotation of the centre of orientation bin `o`.
    #[inline]
    pub fn orientation_matrix(&self, o: u32) -> Matrix3<f64> {
        self.rots[o as usize]
    }

    /// Centre pose (base_from_ee) of a bin: the inverse of D up to the half-widths.
    pub fn center(&self, b: Bin) -> Isometry3<f64> {
        let r = self.orientation_matrix(b.orientation);
        Isometry3::from_parts(
            Translation3::from(self.voxel_center(b.voxel)),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        )
    }

    /// Half-widths of a bin: (voxel edge / 2, roll bin / 2) in (m, rad). The direction cell is
    /// the lattice point's Voronoi cell (see [`Self::direction_cell_radius`]).
    pub fn half_widths(&self) -> (f64, f64) {
        (self.params.voxel / 2.0, self.roll_width / 2.0)
    }

    /// Largest angle from a lattice point to a direction of its Voronoi cell (covering radius),
    /// estimated on a dense sample of the sphere.
    pub fn direction_cell_radius(&self) -> f64 {
        let n = 20_000;
        let golden = PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / n as f64;
                let r = (1.0 - z * z).sqrt();
                let u = Vector3::new(
                    r * (golden * i as f64).cos(),
                    r * (golden * i as f64).sin(),
                    z,
                );
                let k = self.lattice.nearest(&u);
                u.dot(&self.lattice.direction(k)).clamp(-1.0, 1.0).acos()
            })
            .fold(0.0, f64::max)
    }

    /// The mirror image S·b·S⁻¹ of a bin as integer voxel coordinates and orientation (the voxel
    /// may lie outside this grid's box: mirror maps go to the other arm's box).
    pub fn mirror_parts(&self, coords: [i32; 3], orientation: u32) -> ([i32; 3], u32) {
        let (k, r) = self.split(orientation);
        let mk = self.lattice.mirror(k as usize) as u32;
        let mr = self.params.rolls - 1 - r;
        (
            [coords[0], -coords[1] - 1, coords[2]],
            mk * self.params.rolls + mr,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn fast_floor_is_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.5,
            1.0,
            3.999_999,
            1e15 + 0.5,
            -1e15 - 0.5,
        ] {
            assert_eq!(fast_floor(x), x.floor(), "{x}");
        }
        assert!(fast_floor(f64::NAN).is_nan());
    }

    #[test]
    fn fast_atan2_is_within_its_bound() {
        let mut worst = 0.0f64;
        for i in 0..100_000 {
            let t = -PI + 2.0 * PI * i as f64 / 100_000.0;
            let r = 0.1 + (i % 7) as f64;
            let (y, x) = (r * t.sin(), r * t.cos());
            worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
        }
        assert!(worst < 2e-6, "{worst}");
    }

    /// The fast roll bin is the exact one, also for rolls on and next to the bin edges.
    #[test]
    fn roll_bin_of_matches_the_exact_roll() {
        let arm_box = VoxelBox {
            lo: [-2, -2, -2],
            dims: [4, 4, 4],
        };
        let g = Grid::new(GridParams::default(), arm_box).unwrap();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let w = 2.0 * PI / g.params.rolls as f64;
        for i in 0..200_000 {
            let k = rng.random_range(0..g.params.directions as usize);
            // A roll on an edge, within 1e-9..1e-3 rad of one, or anywhere.
            let roll = match i % 3 {
                0 => -PI + w * rng.random_range(0..=g.params.rolls) as f64,
                1 => {
                    -PI + w * rng.random_range(0..g.params.rolls) as f64
                        + rng.random_range(-1e-3..1e-3) * 10f64.powi(-rng.random_range(0..6))
                }
                _ => rng.random_range(-PI..PI),
            };
            // Approach exactly on the lattice direction, or tilted off it.
            let tilt = Rotation3::from_scaled_axis(Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            ));
            let tilt = if i % 2 == 0 {
                Rotation3::identity()
            } else {
                tilt
            };
            let r = tilt.into_inner()
                * g.orientation_matrix(k as u32 * g.params.rolls)
                * Rotation3::from_axis_angle(&Vector3::x_axis(), roll + PI - w / 2.0).into_inner();
            let x: Vector3<f64> = r.column(0).into();
            let y: Vector3<f64> = r.column(1).into();
            assert_eq!(
                g.roll_bin_of(k, &x, &y),
                g.roll_bin(g.roll_of(k, &x, &y)),
                "direction {k}, roll {roll}"
            );
        }
    }
}
