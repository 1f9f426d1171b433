//! Placement (reference Sec. III-D and IV-C): where each humanoid stands, at which table height, and how
//! each tool is mounted on each hand, so that both arms reach the most of their ports' workspaces; and
//! how much they really reach, verified by IK.
//!
//! One algorithm per file:
//!
//! | module | what |
//! |---|---|
//! | [`mount`] | the mount set S_ori: ᴱT_t0(η) = [Rz(yaw)Ry(pitch)Rx(roll), t*] |
//! | [`base_grid`] | base bins D_B: planar cells (x, y, ψ) inside S_B × relative heights (table-height search) |
//! | [`targets`] | tool-base targets ᵂT_t0 per port (optimization subsample and evaluation set) |
//! | [`vote`] | the reference's score matrices H (eqs. base_ijk, Phi_matrix, H_single): efficient and plain |
//! | [`decode`] | eq. decode_bimanual, and the choice of a common table height for all humanoids |
//! | [`exact`] | beyond the reference: exact objective, coarse-to-fine search, joint placement of the humanoids |
//! | [`heuristic`] | the reference's heuristic baseline (Sec. IV-C formula) |
//! | [`evaluate`] | IK-verified reach rate per port |
//! | [`shortfall`] | why a port falls short: its unreached targets by cause |
//! | [`every_port`] | beyond the reference, the default: worst port first, IK in the loop, open assignments |
//! | [`method`] | the method enum (YAML/CLI) and its options; [`method::plan`] runs one (heuristic, voting, exact_planner, every_port: one file each) |
//! | [`report`] | Table II layout (Markdown, JSON) next to the reference's published numbers |
//! | [`plot`] | floor-tile figures (PNG) in the manner of the reference's Fig. 1 and Fig. 5 |
//!
//! An [`ArmModel`] is one arm of one robot with its capability map (the right arm answers through the
//! mirrored left map, reference eq. right_from_left_symmetry). A [`RobotModel`] holds both.
//!
//! "Unreachable" and "no feasible placement" are outcomes (with a reason), never errors; errors are
//! bad input ([`PlacementError`]).

pub mod base_grid;
pub mod bound;
pub mod decode;
pub mod evaluate;
pub mod every_port;
pub mod exact;
mod exact_planner;
pub mod heuristic;
pub mod method;
pub mod mount;
pub mod plot;
pub mod report;
mod setup;
pub mod shortfall;
pub mod targets;
pub mod vote;
mod voting;
mod yaw_bins;

use crate::capmap::{Bin, CapabilityMap, CapmapError};
use crate::kinematics::{ArmChain, Frame, SelfCollision};
use crate::robot::{Robot, RobotError, Side};
use crate::task::stance::StanceBody;
use crate::task::TaskError;
use nalgebra::{Isometry3, Matrix3, Vector3};
use std::sync::Arc;

/// Bad input to placement. Outcomes such as "unreachable" are not errors.
#[derive(Debug, thiserror::Error)]
pub enum PlacementError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Capmap(#[from] CapmapError),
    #[error(
        "procedure '{procedure}' has {ports} ports, but {robots} robot(s) have only {arms} arms"
    )]
    TooManyPorts {
        procedure: String,
        ports: usize,
        robots: usize,
        arms: usize,
    },
    #[error("procedure '{procedure}' assigns its ports to {needed} humanoid(s), but {given} robot(s) were given")]
    RobotCount {
        procedure: String,
        needed: usize,
        given: usize,
    },
    #[error(
        "empty admissible base region for robot '{robot}' in procedure '{procedure}': {reason}"
    )]
    EmptyRegion {
        procedure: String,
        robot: String,
        reason: String,
    },
    #[error("capability map of robot '{robot}' does not match its model: {reason}")]
    MapMismatch { robot: String, reason: String },
    #[error("invalid placement option {field}: {message}")]
    Options { field: String, message: String },
    /// [`method::PlanOptions::cancel`] was set before the planner had a result to return.
    #[error("canceled")]
    Canceled,
}

impl PlacementError {
    pub(crate) fn options(field: impl Into<String>, message: impl Into<String>) -> Self {
        PlacementError::Options {
            field: field.into(),
            message: message.into(),
        }
    }
}

pub use crate::geometry::mirror_rot;

/// Rz(ψ)ᵀ · R for `(s, c) = sin_cos(ψ)`: a world rotation seen from an upright base with yaw ψ.
#[inline]
pub fn rz_t_mul(s: f64, c: f64, r: &Matrix3<f64>) -> Matrix3<f64> {
    let mut out = Matrix3::zeros();
    for j in 0..3 {
        let (x, y, z) = (r[(0, j)], r[(1, j)], r[(2, j)]);
        out[(0, j)] = c * x + s * y;
        out[(1, j)] = -s * x + c * y;
        out[(2, j)] = z;
    }
    out
}

/// A map lookup for one arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArmLookup {
    /// The bin in the stored map (for the mirrored arm: the bin of the mirrored pose).
    pub bin: Option<Bin>,
    /// Compact voxel id in the stored map when the voxel has any reachable bin.
    pub compact: Option<usize>,
    /// Configurations of the bin (0: unreachable).
    pub count: u8,
}

/// One arm of a robot with its capability map: lookups in this arm's base frame, representative
/// configurations for IK seeds, and the reachable voxel centres in this arm's frame.
pub struct ArmModel {
    pub side: Side,
    pub chain: Arc<ArmChain>,
    pub collision: SelfCollision,
    /// The robot's body, arms excluded, at the locked posture in B: what a held tool's shaft must
    /// not pass through (shared by both arms).
    pub body: Arc<StanceBody>,
    pub map: Arc<CapabilityMap>,
    /// The map is the other arm's: queries are mirrored through S (reference eq. right_from_left_symmetry).
    pub mirrored: bool,
    /// Joint signs taking the stored map's arm configuration to this arm's mirrored configuration
    /// (None when the arms are not mirror images joint by joint; then no map seeds for this arm).
    q_signs: Option<Vec<f64>>,
    /// Centres of the stored map's compact voxels, in this arm's base frame.
    centres: Vec<[f64; 3]>,
    /// Centroid of the reachable voxels weighted by their reachable orientations (this arm's base
    /// frame): the heuristic's map centre.
    pub map_centre: Vector3<f64>,
    /// Largest horizontal distance of a reachable voxel centre from the base origin (m).
    pub horizontal_reach: f64,
    /// The stored map's reachable voxels per orientation as z-runs, per pool factor, built on first
    /// use (shared by both arms).
    runs: Arc<std::sync::Mutex<std::collections::BTreeMap<u32, Arc<vote::RunTable>>>>,
}

/// Run tables of one map by pool factor.
type RunCache = Arc<std::sync::Mutex<std::collections::BTreeMap<u32, Arc<vote::RunTable>>>>;

impl std::fmt::Debug for ArmModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArmModel")
            .field("side", &self.side)
            .field("mirrored", &self.mirrored)
            .field("voxels", &self.centres.len())
            .finish()
    }
}

impl ArmModel {
    /// The arm `side` of `robot` answered by `map` (of either arm of the same robot model).
    pub fn new(
        robot: &Robot,
        side: Side,
        map: Arc<CapabilityMap>,
    ) -> Result<ArmModel, PlacementError> {
        let body = Arc::new(StanceBody::new(robot));
        Self::with_runs(robot, side, map, RunCache::default(), body)
    }

    fn with_runs(
        robot: &Robot,
        side: Side,
        map: Arc<CapabilityMap>,
        runs: RunCache,
        body: Arc<StanceBody>,
    ) -> Result<ArmModel, PlacementError> {
        let meta = map.meta();
        map.check_robot(robot)
            .map_err(|e| PlacementError::MapMismatch {
                robot: robot.name().to_string(),
                reason: e.to_string(),
            })?;
        let chain = robot.arm(side).clone();
        if meta.dof != chain.dof() {
            return Err(PlacementError::MapMismatch {
                robot: robot.name().to_string(),
                reason: format!("map has {} joints, arm has {}", meta.dof, chain.dof()),
            });
        }
        let mirrored = map.arm() != side;
        let q_signs = if mirrored {
            robot.mirror_signs(map.arm())
        } else {
            None
        };
        let grid = map.grid();
        let n = map.reachable_voxel_count();
        let mut centres = Vec::with_capacity(n);
        let mut sum = Vector3::zeros();
        let mut weight = 0.0;
        let mut hr: f64 = 0.0;
        for c in 0..n {
            let mut p = grid.voxel_center(map.compact_voxel(c));
            if mirrored {
                p.y = -p.y;
            }
            // Weighted by the voxel's reachable orientations: the centre of the dexterous workspace.
            let w = map.voxel_orientations(c) as f64;
            sum += p * w;
            weight += w;
            hr = hr.max(p.xy().norm());
            centres.push([p.x, p.y, p.z]);
        }
        let map_centre = if weight > 0.0 { sum / weight } else { sum };
        let horizontal_reach = hr + grid.params.voxel;
        Ok(ArmModel {
            side,
            chain,
            collision: SelfCollision::new(robot, side),
            body,
            map,
            mirrored,
            q_signs,
            centres,
            map_centre,
            horizontal_reach,
            runs,
        })
    }

    /// The stored map's orientation bin of a rotation `base_R_ee` of this arm.
    #[inline]
    pub fn orientation_bin(&self, r: &Matrix3<f64>) -> u32 {
        if self.mirrored {
            self.map.grid().orientation_of(&mirror_rot(r))
        } else {
            self.map.grid().orientation_of(r)
        }
    }

    /// Compact voxel of a position of this arm's base frame, None when no bin of it is reachable.
    #[inline]
    pub fn compact_voxel(&self, p: &Vector3<f64>) -> Option<usize> {
        let q = if self.mirrored {
            Vector3::new(p.x, -p.y, p.z)
        } else {
            *p
        };
        let v = self.map.grid().voxel_of(&q)?;
        self.map.compact_id(v)
    }

    /// M(D(base_from_ee)) for this arm.
    #[inline]
    pub fn lookup(&self, f: &Frame) -> ArmLookup {
        let (p, r) = if self.mirrored {
            let m = f.mirrored();
            (m.p, m.r)
        } else {
            (f.p, f.r)
        };
        let grid = self.map.grid();
        let Some(v) = grid.voxel_of(&p) else {
            return ArmLookup {
                bin: None,
                compact: None,
                count: 0,
            };
        };
        let orientation = grid.orientation_of(&r);
        let bin = Bin {
            voxel: v,
            orientation,
        };
        let compact = self.map.compact_id(v);
        let count = compact.map_or(0, |c| self.map.compact_count(c, orientation));
        ArmLookup {
            bin: Some(bin),
            compact,
            count,
        }
    }

    /// The map's z-runs per orientation with pool factor `pool` (stored map's frame; y mirrored at
    /// use for the other arm), built on first use.
    pub fn runs(&self, pool: u32) -> Arc<vote::RunTable> {
        let mut m = self.runs.lock().expect("run cache lock");
        m.entry(pool.max(1))
            .or_insert_with(|| Arc::new(vote::RunTable::new(&self.map, pool)))
            .clone()
    }

    /// Reachable voxel centres (this arm's frame), indexed by the stored map's compact voxel id.
    pub fn centres(&self) -> &[[f64; 3]] {
        &self.centres
    }

    /// A stored configuration in this arm's joint space.
    fn to_arm_q(&self, q: Vec<f64>) -> Option<Vec<f64>> {
        if !self.mirrored {
            return Some(q);
        }
        let s = self.q_signs.as_ref()?;
        Some(q.iter().zip(s).map(|(a, b)| a * b).collect())
    }

    /// Representative configuration of a (stored-map) bin, in this arm's joints: an IK seed.
    pub fn representative(&self, bin: Bin) -> Option<Vec<f64>> {
        self.to_arm_q(self.map.representative(bin)?)
    }

    /// Representative configurations of a compact voxel over all approach faces (IK seeds).
    pub fn voxel_representatives(&self, compact: usize) -> Vec<Vec<f64>> {
        (0..crate::capmap::map::REP_FACES)
            .filter_map(|f| self.map.representative_face(compact, f))
            .filter_map(|q| self.to_arm_q(q))
            .collect()
    }

    /// Whether a tool shaft from the tool base `base_from_t0` along its x axis, `length` long and
    /// `radius` thick, clears the robot's own body (arms excluded).
    pub fn shaft_clear(&self, base_from_t0: &Isometry3<f64>, length: f64, radius: f64) -> bool {
        let a = base_from_t0.translation.vector;
        let b = base_from_t0 * nalgebra::Point3::new(length, 0.0, 0.0);
        self.body.segment_contact(&a, &b.coords, radius).is_none()
    }

    /// Upper bound of the distance from the shoulder to E (m): farther targets are unreachable.
    pub fn reach_bound(&self) -> f64 {
        self.chain.reach_bound()
    }
}

/// A robot with both arms answered by one capability map.
#[derive(Debug)]
pub struct RobotModel {
    pub robot: Arc<Robot>,
    pub arms: [ArmModel; 2],
}

impl RobotModel {
    /// Both arms of `robot` from `map` (of either arm; the other arm is mirrored).
    pub fn new(robot: Arc<Robot>, map: Arc<CapabilityMap>) -> Result<RobotModel, PlacementError> {
        let runs = RunCache::default();
        let body = Arc::new(StanceBody::new(&robot));
        let left =
            ArmModel::with_runs(&robot, Side::Left, map.clone(), runs.clone(), body.clone())?;
        let right = ArmModel::with_runs(&robot, Side::Right, map, runs, body)?;
        Ok(RobotModel {
            robot,
            arms: [left, right],
        })
    }

    pub fn arm(&self, side: Side) -> &ArmModel {
        &self.arms[side.index()]
    }

    pub fn name(&self) -> &str {
        self.robot.name()
    }
}
