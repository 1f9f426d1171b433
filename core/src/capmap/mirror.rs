//! The other arm from one arm's map through the reflection S = diag(1, −1, 1) about the base's x–z
//! plane (reference eqs. right_from_left_symmetry and right_inv_from_left):
//! `M^R(D(T)) = M^L(D(S T S⁻¹))` and `S_map⁻¹,R = { S E S⁻¹ | E ∈ S_map⁻¹,L }`.
//!
//! The grid is built so that S maps bins onto bins (see [`super::grid`]), so mirrored bin centres
//! are bin centres of the other arm's grid and the mirrored map is exact up to the model's own
//! asymmetry.

use super::grid::Bin;
use super::map::{CapabilityMap, Lookup};
use crate::geometry::mirror_y;
use crate::robot::Side;
use nalgebra::Isometry3;
use serde::Serialize;

/// A bin by integer voxel coordinates (base-frame lattice), direction and roll: meaningful
/// across maps of the same resolution (e.g. between arms).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct BinCoords {
    pub voxel: [i32; 3],
    pub direction: u32,
    pub roll: u32,
}

impl CapabilityMap {
    /// Coordinates of a bin of this map.
    pub fn bin_coords(&self, b: Bin) -> BinCoords {
        let (direction, roll) = self.grid().split(b.orientation);
        BinCoords {
            voxel: self.grid().voxel_coords(b.voxel),
            direction,
            roll,
        }
    }

    /// The bin of this map with these coordinates, None outside the box.
    pub fn bin_at(&self, c: BinCoords) -> Option<Bin> {
        Some(Bin {
            voxel: self.grid().voxel_number(c.voxel)?,
            orientation: c.direction * self.grid().params.rolls + c.roll,
        })
    }

    /// Mirror image S·b·S⁻¹ of bin coordinates (an involution).
    pub fn mirror_coords(&self, c: BinCoords) -> BinCoords {
        let o = c.direction * self.grid().params.rolls + c.roll;
        let (voxel, mo) = self.grid().mirror_parts(c.voxel, o);
        let (direction, roll) = self.grid().split(mo);
        BinCoords {
            voxel,
            direction,
            roll,
        }
    }
}

/// One arm's map seen as the other arm's: queries are mirrored into the stored map.
#[derive(Clone, Copy)]
pub struct MirroredMap<'a> {
    map: &'a CapabilityMap,
}

/// A lookup through the mirror.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MirroredLookup {
    /// The bin of the query pose in this (mirrored) arm's coordinates.
    pub bin: Option<BinCoords>,
    /// The stored map's bin that was looked up (the mirror image of `bin`).
    pub stored: Lookup,
}

impl MirroredLookup {
    pub fn reachable(&self) -> bool {
        self.stored.reachable()
    }

    pub fn count(&self) -> u8 {
        self.stored.count
    }
}

impl<'a> MirroredMap<'a> {
    /// The mirror of `map` (a left map answers for the right arm and vice versa).
    pub fn new(map: &'a CapabilityMap) -> Self {
        MirroredMap { map }
    }

    /// The arm this view answers for.
    pub fn side(&self) -> Side {
        self.map.arm().other()
    }

    /// `M^R(D(T)) = M^L(D(S T S⁻¹))` for a pose `base_from_ee` of the mirrored arm.
    ///
    /// ```
    /// # use trocar::capmap::{build, BuildOptions, GridParams, MirroredMap};
    /// # use trocar::robot::{Robot, resolve_robot, Side};
    /// # let Ok(path) = resolve_robot("h1") else { return };
    /// # let robot = Robot::load(&path).unwrap();
    /// # let opts = BuildOptions { grid: GridParams { voxel: 0.1, directions: 12, rolls: 4 }, samples: Some(100_000), ..Default::default() };
    /// let (left, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
    /// let right = MirroredMap::new(&left);
    /// let arm = robot.arm(Side::Right);
    /// let pose = trocar::kinematics::fk(arm, &mut trocar::kinematics::ArmScratch::new(arm), &arm.nominal);
    /// assert!(right.lookup(&pose).reachable());
    /// ```
    pub fn lookup(&self, base_from_ee: &Isometry3<f64>) -> MirroredLookup {
        let stored = self.map.lookup(&mirror_y(base_from_ee));
        MirroredLookup {
            bin: stored
                .bin
                .map(|b| self.map.mirror_coords(self.map.bin_coords(b))),
            stored,
        }
    }

    /// Every reachable bin of the mirrored arm, in its coordinates, with its count.
    pub fn reachable_bins(&self) -> impl Iterator<Item = (BinCoords, u8)> + 'a {
        let map = self.map;
        map.reachable_bins()
            .map(move |(b, n)| (map.mirror_coords(map.bin_coords(b)), n))
    }
}
