//! `robot.yaml`: what the URDF does not say (base frame, arm chains, end-effector offsets, mounts, touches).

use super::{RobotError, Side};
use crate::geometry::iso_xyz_rpy;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A fixed transform written as translation + URDF rpy.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetConfig {
    #[serde(default)]
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl OffsetConfig {
    pub fn iso(&self) -> Isometry3<f64> {
        iso_xyz_rpy(self.xyz, self.rpy)
    }
}

/// One arm's chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    pub tip_link: String,
    pub joints: Vec<String>,
    pub ee_frame: String,
    #[serde(default)]
    pub ee_offset: OffsetConfig,
    pub nominal: Vec<f64>,
}

/// Floor rectangle of the robot's body (legs, pelvis, torso, head; not the arms, which reach over the
/// table), in its base frame: `length` along x, `width` along y, centred at (`x_offset`, 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Footprint {
    pub length: f64,
    pub width: f64,
    /// x of the rectangle's centre in the base frame (m; 0: centred on the base).
    #[serde(default)]
    pub x_offset: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolMountConfig {
    pub translation: [f64; 3],
}

/// The parsed `robot.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    pub name: String,
    pub urdf: PathBuf,
    pub base_frame: String,
    pub standing_base_height: f64,
    #[serde(default)]
    pub crouch_range: [f64; 2],
    pub footprint: Footprint,
    #[serde(default)]
    pub locked_joints: BTreeMap<String, f64>,
    pub arms: BTreeMap<Side, ArmConfig>,
    #[serde(default)]
    pub tool_mount: ToolMountConfig,
    #[serde(default)]
    pub allowed_collisions: Vec<[String; 2]>,
}

impl RobotConfig {
    /// Parse and check a `robot.yaml` text; `path` is only used in messages.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self, RobotError> {
        let err = |message: String| RobotError::Config {
            path: path.to_path_buf(),
            message,
        };
        let cfg: RobotConfig = serde_yaml::from_str(text).map_err(|e| err(e.to_string()))?;
        for side in Side::BOTH {
            let Some(arm) = cfg.arms.get(&side) else {
                return Err(err(format!("arms.{side} is missing")));
            };
            if arm.joints.is_empty() {
                return Err(err(format!("arms.{side}.joints is empty")));
            }
            if arm.nominal.len() != arm.joints.len() {
                return Err(err(format!(
                    "arms.{side}.nominal has {} values for {} joints",
                    arm.nominal.len(),
                    arm.joints.len()
                )));
            }
            let finite = arm.nominal.iter().all(|v| v.is_finite())
                && arm
                    .ee_offset
                    .xyz
                    .iter()
                    .chain(&arm.ee_offset.rpy)
                    .all(|v| v.is_finite());
            if !finite {
                return Err(err(format!("arms.{side}: non-finite number")));
            }
        }
        if !(cfg.standing_base_height.is_finite() && cfg.standing_base_height > 0.0) {
            return Err(err("standing_base_height must be a positive number".into()));
        }
        let [c0, c1] = cfg.crouch_range;
        if !(c0.is_finite() && c1.is_finite() && 0.0 <= c0 && c0 <= c1) {
            return Err(err(format!(
                "crouch_range [{c0}, {c1}] must satisfy 0 <= lo <= hi"
            )));
        }
        if !(cfg.footprint.length > 0.0 && cfg.footprint.width > 0.0) {
            return Err(err("footprint length and width must be positive".into()));
        }
        if !cfg.footprint.x_offset.is_finite() {
            return Err(err("footprint.x_offset: non-finite number".into()));
        }
        if !cfg.tool_mount.translation.iter().all(|v| v.is_finite()) {
            return Err(err("tool_mount.translation: non-finite number".into()));
        }
        Ok(cfg)
    }

    pub fn arm(&self, side: Side) -> &ArmConfig {
        &self.arms[&side]
    }
}
