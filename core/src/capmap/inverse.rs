//! The inverse capability map S_map⁻¹ (reference eq. inv_map_set): `ee_from_base = (base_from_ee)⁻¹`
//! at the centre of every reachable bin, for base-placement queries
//! `world_from_base = world_from_t0 · (ee_from_t0)⁻¹ · ee_from_base`.
//!
//! Stored factored, grouped by orientation bin (the order that helps a placement optimizer): the
//! map keeps, per orientation `o`, the rotation `R_oᵀ` of ee_from_base and the set of reachable
//! voxels as a bitset (`inverse_bits`), so an entry's translation is `−R_oᵀ p_v` (nine flops from
//! the voxel centre `p_v`). All entries of a group share the base rotation
//! `world_from_ee · R_oᵀ`; a humanoid base is upright, so an optimizer can skip every group whose
//! [`OrientationGroup::base_z_in_ee`] is not world z seen from E, before touching its voxels.
//! (Storing a translation per reachable bin would take ~28 B × 10⁷ bins.)

use super::grid::Bin;
use super::map::CapabilityMap;
use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// One reachable bin seen from E: `ee_from_base` at the bin centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseEntry {
    pub bin: Bin,
    /// Translation of ee_from_base (m).
    pub translation: [f32; 3],
    /// Rotation of ee_from_base, quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// Configurations of the bin (≥ 1).
    pub count: u8,
}

impl InverseEntry {
    /// ee_from_base as an isometry.
    pub fn ee_from_base(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.rotation.map(|v| v as f64);
        let t = self.translation.map(|v| v as f64);
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }
}

/// The inverse map of a [`CapabilityMap`] (borrowed view; nothing is copied).
#[derive(Clone, Copy)]
pub struct InverseMap<'a> {
    map: &'a CapabilityMap,
}

/// All reachable bins of one orientation bin.
#[derive(Clone, Copy)]
pub struct OrientationGroup<'a> {
    map: &'a CapabilityMap,
    pub orientation: u32,
    /// ee_from_base rotation (x, y, z, w), shared by the group.
    pub rotation: [f32; 4],
    rt: Matrix3<f64>,
}

impl<'a> InverseMap<'a> {
    pub(crate) fn new(map: &'a CapabilityMap) -> Self {
        InverseMap { map }
    }

    /// Number of entries (= reachable bins).
    pub fn len(&self) -> u64 {
        self.map.reachable_bin_count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The group of orientation `o`.
    pub fn group(&self, o: u32) -> OrientationGroup<'a> {
        let r = self.map.inverse_rot();
        let i = o as usize * 4;
        let rotation = [r[i], r[i + 1], r[i + 2], r[i + 3]];
        // The exact rotation from the grid (the stored f32 quaternion is its rounding).
        let rt = self.map.grid().orientation_matrix(o).transpose();
        OrientationGroup {
            map: self.map,
            orientation: o,
            rotation,
            rt,
        }
    }

    /// Every orientation group (also those without reachable voxels; see [`OrientationGroup::len`]).
    pub fn groups(&self) -> impl Iterator<Item = OrientationGroup<'a>> + 'a {
        let me = *self;
        (0..self.map.grid().orientations() as u32).map(move |o| me.group(o))
    }

    /// Every entry, orientation-major.
    ///
    /// ```
    /// # use trocar::capmap::{build, BuildOptions, GridParams};
    /// # use trocar::robot::{Robot, resolve_robot, Side};
    /// # let Ok(path) = resolve_robot("h1") else { return };
    /// # let robot = Robot::load(&path).unwrap();
    /// # let opts = BuildOptions { grid: GridParams { voxel: 0.1, directions: 12, rolls: 4 }, samples: Some(100_000), ..Default::default() };
    /// let (map, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
    /// let inv = map.inverse();
    /// assert_eq!(inv.iter().count() as u64, inv.len());
    /// // Each entry inverts its bin centre: ee_from_base · base_from_ee = identity.
    /// let e = inv.iter().next().unwrap();
    /// let id = e.ee_from_base() * map.grid().center(e.bin);
    /// assert!(id.translation.vector.norm() < 1e-5 && id.rotation.angle() < 1e-5);
    /// ```
    pub fn iter(&self) -> impl Iterator<Item = InverseEntry> + 'a {
        self.groups().flat_map(|g| g.entries())
    }
}

impl<'a> OrientationGroup<'a> {
    /// Base z axis expressed in E (`R_oᵀ e_z`): for an upright base this must equal world z seen
    /// from E, `(world_from_ee)ᵀ e_z`.
    pub fn base_z_in_ee(&self) -> Vector3<f64> {
        self.rt.column(2).into()
    }

    /// Reachable voxels of the group.
    pub fn len(&self) -> usize {
        self.row().iter().map(|w| w.count_ones() as usize).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.row().iter().all(|&w| w == 0)
    }

    fn row(&self) -> &'a [u64] {
        let w = self.map.words_per_orientation();
        let o = self.orientation as usize;
        &self.map.inverse_bits()[o * w..(o + 1) * w]
    }

    /// Compact ids of the group's reachable voxels, ascending.
    pub(crate) fn compact_voxels(&self) -> impl Iterator<Item = usize> + 'a {
        self.row().iter().enumerate().flat_map(|(w, &x)| {
            let mut x = x;
            std::iter::from_fn(move || {
                if x == 0 {
                    return None;
                }
                let b = x.trailing_zeros() as usize;
                x &= x - 1;
                Some(w * 64 + b)
            })
        })
    }

    /// The group's entries.
    pub fn entries(&self) -> impl Iterator<Item = InverseEntry> + 'a {
        let g = *self;
        self.compact_voxels().map(move |c| {
            let v = g.map.compact_voxel(c);
            let p = g.map.grid().voxel_center(v);
            let t = -(g.rt * p);
            InverseEntry {
                bin: Bin {
                    voxel: v,
                    orientation: g.orientation,
                },
                translation: [t.x as f32, t.y as f32, t.z as f32],
                rotation: g.rotation,
                count: g.map.compact_count(c, g.orientation),
            }
        })
    }
}

impl CapabilityMap {
    /// The inverse map S_map⁻¹.
    pub fn inverse(&self) -> InverseMap<'_> {
        InverseMap::new(self)
    }
}
