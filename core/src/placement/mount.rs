//! The tool-mount set S_ori (reference eq. Sori): ᴱT_t0(η) = [Rz(yaw)·Ry(pitch)·Rx(roll), t*] with the
//! fixed translation t* of `robot.yaml` (`tool_mount.translation`) and (roll, pitch, yaw) on a grid.
//! Default (reference Sec. IV-C): pitch and yaw in [−30°, 30°] in 15° steps, roll 0 — 25 mounts; the
//! default mount (all angles 0) is the one of the *Optimize Base* and *Heuristic* baselines.
//!
//! ```
//! use trocar::placement::mount::{MountOptions, MountSet};
//! let set = MountSet::new(&MountOptions::default(), [0.0; 3]).unwrap();
//! assert_eq!(set.len(), 25);
//! let d = &set.mounts[set.default];
//! assert_eq!((d.roll, d.pitch, d.yaw), (0.0, 0.0, 0.0));
//! // t0 seen from E and back.
//! let m = &set.mounts[7];
//! let id = m.ee_from_t0() * m.t0_from_ee();
//! assert!(id.translation.vector.norm() < 1e-12 && id.rotation.angle() < 1e-12);
//! ```

use super::PlacementError;
use crate::geometry::iso_xyz_rpy;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// Angle grids of the mount set (degrees on the wire).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountOptions {
    /// Half-range of pitch and yaw (deg): angles in [−range, range].
    pub range_deg: f64,
    /// Step of pitch and yaw (deg).
    pub step_deg: f64,
    /// Roll angles (deg).
    pub rolls_deg: Vec<f64>,
}

impl Default for MountOptions {
    fn default() -> Self {
        MountOptions {
            range_deg: 30.0,
            step_deg: 15.0,
            rolls_deg: vec![0.0],
        }
    }
}

/// One tool mount: URDF-convention angles (rad) and the fixed translation (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mount {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub translation: [f64; 3],
}

impl Mount {
    /// The identity orientation at translation `t`.
    pub fn identity(t: [f64; 3]) -> Mount {
        Mount {
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.0,
            translation: t,
        }
    }

    /// ᴱT_t0.
    pub fn ee_from_t0(&self) -> Isometry3<f64> {
        iso_xyz_rpy(self.translation, [self.roll, self.pitch, self.yaw])
    }

    /// (ᴱT_t0)⁻¹.
    pub fn t0_from_ee(&self) -> Isometry3<f64> {
        self.ee_from_t0().inverse()
    }

    /// Angles in degrees (roll, pitch, yaw).
    pub fn rpy_deg(&self) -> [f64; 3] {
        [
            self.roll.to_degrees(),
            self.pitch.to_degrees(),
            self.yaw.to_degrees(),
        ]
    }
}

/// The discrete mount set; `default` indexes the identity orientation.
#[derive(Debug, Clone, PartialEq)]
pub struct MountSet {
    pub mounts: Vec<Mount>,
    pub default: usize,
}

/// Mounts beyond this are refused (masks in [`super::exact`] hold 64 bits).
pub const MAX_MOUNTS: usize = 64;

impl MountSet {
    /// Every (roll, pitch, yaw) of the grids, pitch-major then yaw, at translation `t`.
    pub fn new(opts: &MountOptions, t: [f64; 3]) -> Result<MountSet, PlacementError> {
        let bad = |m: String| Err(PlacementError::options("mounts", m));
        if !(opts.range_deg.is_finite() && (0.0..=90.0).contains(&opts.range_deg)) {
            return bad(format!("range_deg {} is outside [0, 90]", opts.range_deg));
        }
        if !(opts.step_deg.is_finite() && opts.step_deg > 0.0) {
            return bad(format!("step_deg {} must be positive", opts.step_deg));
        }
        if opts.rolls_deg.is_empty() || !opts.rolls_deg.iter().all(|r| r.is_finite()) {
            return bad("rolls_deg must list finite angles".into());
        }
        if !t.iter().all(|v| v.is_finite()) {
            return bad("translation must be finite".into());
        }
        let k = (opts.range_deg / opts.step_deg + 1e-9).floor() as i64;
        let angles: Vec<f64> = (-k..=k)
            .map(|i| (i as f64 * opts.step_deg).to_radians())
            .collect();
        let mut mounts = Vec::new();
        for &r in &opts.rolls_deg {
            for &p in &angles {
                for &y in &angles {
                    mounts.push(Mount {
                        roll: r.to_radians(),
                        pitch: p,
                        yaw: y,
                        translation: t,
                    });
                }
            }
        }
        if mounts.len() > MAX_MOUNTS {
            return bad(format!("{} mounts, at most {MAX_MOUNTS}", mounts.len()));
        }
        let default = mounts
            .iter()
            .position(|m| m.roll == 0.0 && m.pitch == 0.0 && m.yaw == 0.0)
            .unwrap_or_else(|| {
                // No zero roll listed: the zero pitch/yaw of the first roll.
                mounts
                    .iter()
                    .position(|m| m.pitch == 0.0 && m.yaw == 0.0)
                    .unwrap_or(0)
            });
        Ok(MountSet { mounts, default })
    }

    /// Only the default mount (the *Optimize Base* and *Heuristic* baselines).
    pub fn default_only(t: [f64; 3]) -> MountSet {
        MountSet {
            mounts: vec![Mount::identity(t)],
            default: 0,
        }
    }

    /// (ᴱT_t0)⁻¹ of every mount, in order.
    pub fn t0_from_ee(&self) -> Vec<Isometry3<f64>> {
        self.mounts.iter().map(Mount::t0_from_ee).collect()
    }

    pub fn len(&self) -> usize {
        self.mounts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mounts.is_empty()
    }
}
