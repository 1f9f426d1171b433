//! Tool-base targets per port: tool-tip poses sampled uniformly in the port's cone, each inverted to its
//! RCM-compliant tool-base poses ᵂT_t0 (reference eq. G_T0_star, via [`crate::task::targets`]).
//!
//! Targets are sampled once at the table's default height h0. Changing the table height moves the
//! whole table frame vertically (ᵂT_T(h) = Trans(0, 0, h) · Ry(tilt)), so the targets at height h are
//! the targets at h0 moved by h − h0 along world z ([`TaskTargets::shifted`]).
//!
//! Two sets with independent seeds: a small **optimization subsample** (what the placement methods
//! see) and the **evaluation set** of N = 10⁴ targets per port (reference Sec. IV-C), so the reported
//! reach is measured on targets the optimizer has not seen.

use super::PlacementError;
use crate::robot::Side;
use crate::task::cone::Cone;
use crate::task::procedure::Procedure;
use crate::task::rcm::RcmOptions;
use crate::task::targets::{sample_targets, SampleOptions};
use nalgebra::{Isometry3, Translation3, Vector3};
use rayon::prelude::*;

/// One tool-tip target and its RCM-compliant tool-base poses (world frame at height h0).
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub world_from_tip: Isometry3<f64>,
    pub world_from_t0: Vec<Isometry3<f64>>,
}

/// The targets of one port.
#[derive(Debug, Clone, PartialEq)]
pub struct PortTargets {
    /// Port id (1-based, as in Table II).
    pub port: usize,
    pub humanoid: usize,
    pub arm: Side,
    pub tool: String,
    /// ᵂp_rcm at h0.
    pub rcm: Vector3<f64>,
    /// The cone in W at h0.
    pub cone: Cone,
    pub targets: Vec<Target>,
}

impl PortTargets {
    /// The port without its targets.
    pub fn clone_header(&self) -> PortTargets {
        PortTargets {
            port: self.port,
            humanoid: self.humanoid,
            arm: self.arm,
            tool: self.tool.clone(),
            rcm: self.rcm,
            cone: self.cone,
            targets: Vec::new(),
        }
    }

    /// Every tool-base pose of every target.
    pub fn tool_bases(&self) -> impl Iterator<Item = &Isometry3<f64>> {
        self.targets.iter().flat_map(|t| t.world_from_t0.iter())
    }
}

/// The targets of every port of a procedure, sampled at table height `h0`.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskTargets {
    pub h0: f64,
    pub ports: Vec<PortTargets>,
}

impl TaskTargets {
    /// The targets of port `id`.
    pub fn port(&self, id: usize) -> Option<&PortTargets> {
        self.ports.iter().find(|p| p.port == id)
    }

    /// The port held by `arm` of `humanoid`, if any.
    pub fn arm_port(&self, humanoid: usize, arm: Side) -> Option<&PortTargets> {
        self.ports
            .iter()
            .find(|p| p.humanoid == humanoid && p.arm == arm)
    }

    /// ᵂT at table height `h` of a pose given at h0.
    pub fn shifted(&self, h: f64, pose: &Isometry3<f64>) -> Isometry3<f64> {
        Translation3::new(0.0, 0.0, h - self.h0) * pose
    }

    /// The same targets with each port on the humanoid and arm of `assignment` (port id, humanoid,
    /// arm); ports it does not name keep theirs.
    pub fn reassigned(&self, assignment: &[(usize, usize, Side)]) -> TaskTargets {
        let mut out = self.clone();
        for p in &mut out.ports {
            if let Some(&(_, h, side)) = assignment.iter().find(|a| a.0 == p.port) {
                p.humanoid = h;
                p.arm = side;
            }
        }
        out
    }

    /// The first `n` targets of every port (a prefix keeps the sample uniform).
    pub fn truncated(&self, n: usize) -> TaskTargets {
        TaskTargets {
            h0: self.h0,
            ports: self
                .ports
                .iter()
                .map(|p| PortTargets {
                    targets: p.targets.iter().take(n).cloned().collect(),
                    ..p.clone()
                })
                .collect(),
        }
    }
}

/// Where targets come from (REACH-style seam): the default samples the cones.
pub trait TargetGenerator: Sync {
    /// `n` targets per port of `procedure` from `seed`, at the table's default height.
    fn generate(
        &self,
        procedure: &Procedure,
        n: usize,
        seed: u64,
    ) -> Result<TaskTargets, PlacementError>;
}

/// Uniform samples of each port's cone, inverted with [`crate::task::rcm::rcm_candidates`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ConeTargets {
    pub rcm: RcmOptions,
}

/// Seed of port `id`'s sample from a run seed (ports draw independent streams).
pub fn port_seed(seed: u64, port: usize) -> u64 {
    let mut z = seed ^ (port as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Salt separating the optimization subsample's seed from the evaluation set's.
pub const OPTIMIZATION_SALT: u64 = 0x0b71_31e5_5a17_0001;

impl TargetGenerator for ConeTargets {
    fn generate(
        &self,
        procedure: &Procedure,
        n: usize,
        seed: u64,
    ) -> Result<TaskTargets, PlacementError> {
        let h0 = procedure.table.default_height;
        let placed = procedure.placed(h0)?;
        let ports: Result<Vec<PortTargets>, PlacementError> = placed
            .ports
            .par_iter()
            .map(|port| {
                let tool = procedure.tool_of(port.id)?;
                let opts = SampleOptions {
                    n,
                    seed: port_seed(seed, port.id),
                    rcm: self.rcm,
                };
                let set = sample_targets(&port.cone, tool, &opts)?;
                Ok(PortTargets {
                    port: port.id,
                    humanoid: port.humanoid,
                    arm: port.arm,
                    tool: port.tool.clone(),
                    rcm: port.rcm,
                    cone: port.cone,
                    targets: set
                        .targets
                        .into_iter()
                        .map(|t| Target {
                            world_from_tip: t.world_from_tip,
                            world_from_t0: t
                                .candidates
                                .into_iter()
                                .map(|c| c.world_from_t0)
                                .collect(),
                        })
                        .collect(),
                })
            })
            .collect();
        Ok(TaskTargets { h0, ports: ports? })
    }
}
