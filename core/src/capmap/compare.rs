//! Agreement of two capability maps of one robot at one resolution: of the bins either calls
//! reachable, the fraction both do (Jaccard index). Maps of different arms are compared through
//! the mirror S (the first map's bins reflected into the second's arm), which is how the mirrored
//! left map is checked against a map built directly for the right arm.

use super::map::CapabilityMap;
use super::mirror::MirroredMap;
use super::CapmapError;
use serde::Serialize;

/// What two maps share.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Agreement {
    /// Whether the first map's bins were mirrored into the second's arm.
    pub mirrored: bool,
    /// Reachable bins of the first map, of the second, and of both.
    pub first: u64,
    pub second: u64,
    pub both: u64,
    /// `both / (first + second − both)`; 1 for two empty maps.
    pub jaccard: f64,
}

/// The agreement of `a` and `b` (see the module documentation). Refused when the maps are of
/// different robot models or grids.
///
/// ```
/// use trocar::capmap::{build, compare, BuildOptions, GridParams};
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # let Ok(path) = resolve_robot("h1") else { return };
/// let robot = Robot::load(&path).unwrap();
/// let grid = GridParams { voxel: 0.1, directions: 12, rolls: 4 };
/// let opts = BuildOptions { grid, samples: Some(50_000), ..Default::default() };
/// let (left, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
/// let a = compare::agreement(&left, &left).unwrap();
/// assert_eq!((a.both, a.jaccard, a.mirrored), (left.reachable_bin_count(), 1.0, false));
/// let coarser = BuildOptions { grid: GridParams { rolls: 2, ..grid }, ..opts };
/// let (other, _) = build(&robot, Side::Left, &coarser, &|_| {}).unwrap();
/// assert!(compare::agreement(&left, &other).unwrap_err().to_string().contains("grids differ"));
/// ```
pub fn agreement(a: &CapabilityMap, b: &CapabilityMap) -> Result<Agreement, CapmapError> {
    let (ma, mb) = (a.meta(), b.meta());
    if ma.model_hash != mb.model_hash {
        return Err(CapmapError::ModelsDiffer {
            first_robot: ma.robot.clone(),
            first: ma.model_hash.chars().take(12).collect(),
            second_robot: mb.robot.clone(),
            second: mb.model_hash.chars().take(12).collect(),
        });
    }
    if ma.grid != mb.grid {
        return Err(CapmapError::GridsDiffer {
            first: ma.grid.to_string(),
            second: mb.grid.to_string(),
        });
    }
    let mirrored = a.arm() != b.arm();
    let in_b = |c| b.bin_at(c).is_some_and(|bin| b.reachable(bin));
    let both = if mirrored {
        MirroredMap::new(a)
            .reachable_bins()
            .filter(|&(c, _)| in_b(c))
            .count()
    } else {
        a.reachable_bins()
            .filter(|&(bin, _)| in_b(a.bin_coords(bin)))
            .count()
    } as u64;
    let (first, second) = (a.reachable_bin_count(), b.reachable_bin_count());
    let union = first + second - both;
    Ok(Agreement {
        mirrored,
        first,
        second,
        both,
        jaccard: if union == 0 {
            1.0
        } else {
            both as f64 / union as f64
        },
    })
}
