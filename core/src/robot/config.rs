//! `robot.yaml`: what the URDF does not say (base frame, arm chains, end-effector offsets, mounts, touches).

use super::limits::{check_angles, check_lengths, within, MAX_DOF, MAX_LENGTH};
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
    pub(crate) fn iso(&self) -> Isometry3<f64> {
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
        let cfg: RobotConfig = crate::yaml::from_str(text).map_err(|e| err(e.to_string()))?;
        for side in Side::BOTH {
            let Some(arm) = cfg.arms.get(&side) else {
                return Err(err(format!("arms.{side} is missing")));
            };
            if arm.joints.is_empty() {
                return Err(err(format!("arms.{side}.joints is empty")));
            }
            if arm.joints.len() > MAX_DOF {
                return Err(RobotError::TooManyJoints {
                    path: path.to_path_buf(),
                    arm: side,
                    count: arm.joints.len(),
                    max: MAX_DOF,
                });
            }
            if arm.nominal.len() != arm.joints.len() {
                return Err(err(format!(
                    "arms.{side}.nominal has {} values for {} joints",
                    arm.nominal.len(),
                    arm.joints.len()
                )));
            }
            // Nominal values are bounded by each joint's kind once the URDF is read.
            if !arm.nominal.iter().all(|v| v.is_finite()) {
                return Err(err(format!("arms.{side}.nominal: non-finite number")));
            }
            check_lengths(&format!("arms.{side}.ee_offset.xyz"), &arm.ee_offset.xyz)
                .and_then(|()| {
                    check_angles(&format!("arms.{side}.ee_offset.rpy"), &arm.ee_offset.rpy)
                })
                .map_err(err)?;
        }
        let positive = |field: &str, v: f64| {
            if within(v, MAX_LENGTH) && v > 0.0 {
                Ok(())
            } else {
                Err(format!(
                    "{field}: {v:?} is not a positive number up to {MAX_LENGTH} m"
                ))
            }
        };
        positive("standing_base_height", cfg.standing_base_height)
            .and_then(|()| positive("footprint.length", cfg.footprint.length))
            .and_then(|()| positive("footprint.width", cfg.footprint.width))
            .and_then(|()| check_lengths("crouch_range", &cfg.crouch_range))
            .and_then(|()| check_lengths("footprint.x_offset", &[cfg.footprint.x_offset]))
            .and_then(|()| check_lengths("tool_mount.translation", &cfg.tool_mount.translation))
            .map_err(err)?;
        let [c0, c1] = cfg.crouch_range;
        if !(0.0 <= c0 && c0 <= c1) {
            return Err(err(format!(
                "crouch_range [{c0}, {c1}] must satisfy 0 <= lo <= hi"
            )));
        }
        // Locked values too are bounded by their joint's kind once the URDF is read.
        if let Some((joint, v)) = cfg.locked_joints.iter().find(|(_, v)| !v.is_finite()) {
            return Err(err(format!("locked_joints.{joint}: {v:?} is not finite")));
        }
        Ok(cfg)
    }

    pub fn arm(&self, side: Side) -> &ArmConfig {
        &self.arms[&side]
    }
}
