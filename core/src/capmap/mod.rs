//! Capability maps (reference Sec. III-B): which end-effector poses `base_from_ee` an arm reaches
//! without self-collision, on a 5D grid of voxels × approach directions × rolls.
//!
//! - [`grid`]: the bins and the discretization operator D (and its inverse, the bin centre);
//! - [`direction`]: the approach-direction lattice with an exact O(1) nearest lookup;
//! - [`build`](mod@build): sampling joint configurations (stratified or random), FK, self-collision,
//!   binning, convergence by doubling; parallel and deterministic;
//! - [`CapabilityMap`] ([`map`]): the compact map with per-bin and per-voxel counts and IK seeds;
//! - [`inverse`]: the inverse map S_map⁻¹ (ee_from_base of every reachable bin centre);
//! - [`mirror`]: the right arm from the left map through S = diag(1, −1, 1);
//! - [`file`](mod@file): the versioned, checksummed, memory-mapped file format; [`cache`]: where built maps live;
//! - [`stats`]: summaries and the aggregates pictured by `trocar capmap plot`;
//! - [`validate`]: recall, precision (IK) and beyond-reach checks.
//!
//! "Unreachable" is an outcome ([`Lookup::reachable`] is false), never an error.

mod boxik;
pub mod build;
pub mod cache;
pub mod compare;
mod consistency;
pub mod direction;
pub mod file;
pub mod grid;
mod huge;
pub mod inverse;
pub mod map;
pub mod mirror;
pub mod stats;
pub mod validate;

pub use build::{build, BuildEvent, BuildOptions, BuildReport, Frontier, Sampler};
pub use direction::DirectionLattice;
pub use grid::{Bin, Grid, GridParams, VoxelBox};
pub use inverse::{InverseEntry, InverseMap, OrientationGroup};
pub use map::{CapabilityMap, ConvergencePoint, Lookup, MapMeta};
pub use mirror::MirroredMap;

use crate::robot::Side;
use std::path::PathBuf;

/// Why a capability map could not be built, stored or used. Each file error names the file and
/// says what is wrong with it; a refused file is never used.
#[derive(Debug, thiserror::Error)]
pub enum CapmapError {
    #[error("invalid capability-map grid: {0}")]
    BadGrid(String),
    #[error("invalid build options: {0}")]
    BadOptions(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a trocar capability map (bad magic bytes)")]
    NotAMap { path: PathBuf },
    #[error("{path}: truncated capability map: {actual} bytes, the header promises {expected}")]
    Truncated {
        path: PathBuf,
        expected: u64,
        actual: u64,
    },
    #[error("{path}: capability map format version {found}, this build reads version {expected}; rebuild it")]
    WrongVersion {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: corrupt capability map: checksum {computed:08x} does not match the stored {stored:08x}")]
    Corrupt {
        path: PathBuf,
        stored: u32,
        computed: u32,
    },
    #[error("{path}: corrupt capability map header: {message}")]
    BadHeader { path: PathBuf, message: String },
    #[error(
        "{path}: capability map is for model {found} of robot '{found_robot}', but robot '{expected_robot}' has model {expected} (URDF or robot.yaml changed); rebuild it"
    )]
    ModelMismatch {
        path: PathBuf,
        found_robot: String,
        found: String,
        expected_robot: String,
        expected: String,
    },
    #[error("{path}: capability map grid is {found}, expected {expected}")]
    GridMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{path}: capability map is for the {found} arm, expected the {expected} arm")]
    ArmMismatch {
        path: PathBuf,
        found: Side,
        expected: Side,
    },
    #[error(
        "{path}: capability map was built with settings {found}, expected {expected}; rebuild it"
    )]
    SettingsMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{path}: the file's approach-direction lattice differs from this build's (different trocar version or platform); rebuild it")]
    LatticeMismatch { path: PathBuf },
    #[error(
        "bin {bin:?} is outside the map's grid ({voxels} voxels × {orientations} orientations)"
    )]
    BinOutsideGrid {
        bin: Bin,
        voxels: usize,
        orientations: usize,
    },
    #[error("the maps' grids differ: {first} against {second}")]
    GridsDiffer { first: String, second: String },
    #[error("the maps are of different robot models: {first} of '{first_robot}' against {second} of '{second_robot}'")]
    ModelsDiffer {
        first_robot: String,
        first: String,
        second_robot: String,
        second: String,
    },
    #[error("the map was built for model {map} of robot '{map_robot}', not for model {given} of robot '{given_robot}'")]
    WrongRobot {
        map_robot: String,
        map: String,
        given_robot: String,
        given: String,
    },
}
