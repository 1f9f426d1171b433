//! Surgical instruments and their forward kinematics ᵗ⁰T_tip (reference eq. tool_fk_piecewise).
//!
//! Both tools have a straight shaft along +x of the tool base `t0`, a shaft length `L`, an insertion
//! range `[s_min, s_max]` for the distance `s` from `t0` to the RCM along the shaft (reference eq.
//! rcm_insertion, `p_rcm = p_t0 + s·a`) and an RCM tolerance `ε_rcm` on ‖g_rcm‖.
//!
//! - **Endoscope** (passive): ᵗ⁰T_tip = Trans(L, 0, 0) · Ry(view_angle) — a rigid transform; with the
//!   default `view_angle = 0` the tip x axis (viewing axis) is the shaft axis. A 0° scope may be declared
//!   `roll_free`: turning it about its shaft only rotates the image (which the video chain rotates back),
//!   so its tool-base roll about the shaft is free, as for the wristed tool.
//! - **Wristed instrument** (active, 3 DoF, gripper jaw ignored):
//!   ᵗ⁰T_tip(q) = Trans(L,0,0) · Ry(q_pitch) · Trans(l_py,0,0) · Rz(q_yaw) · Trans(l_yr,0,0) · Rx(q_roll)
//!   · Trans(l_rt,0,0). The roll axis is the tip x axis, so the tip position does not depend on q_roll.
//!
//! ```
//! use trocar::task::tool::Tool;
//! let tool = Tool::load_named("wristed").unwrap();
//! assert_eq!(tool.dof(), 3);
//! let t = tool.t0_from_tip(&[0.0, 0.0, 0.0]).unwrap();
//! let reach = tool.shaft_length + tool.wrist().unwrap().yaw_to_tip() + tool.wrist().unwrap().pitch_to_yaw;
//! assert!((t.translation.vector.x - reach).abs() < 1e-12);
//! assert!(tool.t0_from_tip(&[0.0]).is_err());
//! ```

use super::{config_dir, finite, TaskError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Joints of the wristed instrument: pitch, yaw, roll.
pub const WRIST_DOF: usize = 3;

/// An instrument: shaft, insertion range, RCM tolerance and its distal kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Tool {
    /// The name used to refer to the tool (its file stem for shipped tools).
    pub name: String,
    /// m, from `t0` to the tip (endoscope) or to the wrist pitch axis (wristed).
    pub shaft_length: f64,
    /// m, `[s_min, s_max]`: allowed distance from `t0` to the RCM along the shaft.
    pub insertion_range: [f64; 2],
    /// m, tolerance on ‖g_rcm‖.
    pub eps_rcm: f64,
    pub kind: ToolKind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolKind {
    /// Passive: rigid tip; `view_angle` (rad) rotates the tip frame about t0's y axis. `roll_free`
    /// (0° scopes only): the roll about the shaft is free (the image is rotated back).
    Endoscope { view_angle: f64, roll_free: bool },
    /// Active: a distal pitch–yaw–roll wrist.
    Wristed(Wrist),
}

/// The wrist of the wristed instrument (lengths in m, limits in rad, joints pitch, yaw, roll).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrist {
    pub pitch_to_yaw: f64,
    pub yaw_to_roll: f64,
    pub roll_to_tip: f64,
    pub lower: [f64; WRIST_DOF],
    pub upper: [f64; WRIST_DOF],
}

impl Wrist {
    /// Distance from the yaw axis to the tip along the tip x axis.
    pub fn yaw_to_tip(&self) -> f64 {
        self.yaw_to_roll + self.roll_to_tip
    }

    /// Largest distance from the pitch axis to the tip.
    pub fn reach(&self) -> f64 {
        self.pitch_to_yaw + self.yaw_to_tip()
    }

    /// Pose of the tip in the wrist base frame (t0 moved to the pitch axis).
    pub fn fk(&self, q: &[f64; WRIST_DOF]) -> Isometry3<f64> {
        let tx = |l: f64| {
            Isometry3::from_parts(Translation3::new(l, 0.0, 0.0), UnitQuaternion::identity())
        };
        let rot = |axis: Vector3<f64>, a: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_scaled_axis(axis * a),
            )
        };
        rot(Vector3::y(), q[0])
            * tx(self.pitch_to_yaw)
            * rot(Vector3::z(), q[1])
            * tx(self.yaw_to_roll)
            * rot(Vector3::x(), q[2])
            * tx(self.roll_to_tip)
    }

    /// Whether `q` is within the joint limits (plus `tol`).
    pub fn within_limits(&self, q: &[f64; WRIST_DOF], tol: f64) -> bool {
        (0..WRIST_DOF).all(|i| q[i] >= self.lower[i] - tol && q[i] <= self.upper[i] + tol)
    }
}

impl Tool {
    /// Number of tool joints (0 for the endoscope).
    pub fn dof(&self) -> usize {
        match self.kind {
            ToolKind::Endoscope { .. } => 0,
            ToolKind::Wristed(_) => WRIST_DOF,
        }
    }

    pub fn is_passive(&self) -> bool {
        matches!(self.kind, ToolKind::Endoscope { .. })
    }

    pub fn wrist(&self) -> Option<&Wrist> {
        match &self.kind {
            ToolKind::Wristed(w) => Some(w),
            ToolKind::Endoscope { .. } => None,
        }
    }

    /// `"endoscope"` or `"wristed"`.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            ToolKind::Endoscope { .. } => "endoscope",
            ToolKind::Wristed(_) => "wristed",
        }
    }

    /// Tool forward kinematics ᵗ⁰T_tip(q); `q` has [`Tool::dof`] values.
    pub fn t0_from_tip(&self, q: &[f64]) -> Result<Isometry3<f64>, TaskError> {
        if q.len() != self.dof() {
            return Err(TaskError::JointCount {
                tool: self.name.clone(),
                expected: self.dof(),
                got: q.len(),
            });
        }
        let shaft = Isometry3::from_parts(
            Translation3::new(self.shaft_length, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        Ok(match &self.kind {
            ToolKind::Endoscope { view_angle, .. } => {
                shaft
                    * Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_euler_angles(0.0, *view_angle, 0.0),
                    )
            }
            ToolKind::Wristed(w) => shaft * w.fk(&[q[0], q[1], q[2]]),
        })
    }

    /// Range of the distance from the RCM to the shaft end (tip of the endoscope, wrist pitch axis of the
    /// wristed tool) allowed by the insertion range: `[L - s_max, L - s_min]`.
    pub fn shaft_end_depth(&self) -> [f64; 2] {
        [
            self.shaft_length - self.insertion_range[1],
            self.shaft_length - self.insertion_range[0],
        ]
    }

    /// Tip distances from the RCM for which every wrist configuration has an allowed insertion
    /// (endoscope: exactly the allowed tip distances). Cones must lie within this range.
    pub fn safe_tip_distance(&self) -> [f64; 2] {
        let [lo, hi] = self.shaft_end_depth();
        let reach = self.wrist().map_or(0.0, Wrist::reach);
        [lo + reach, hi - reach]
    }

    /// Parse and check a tool YAML text; `path` is only used in messages.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Tool, TaskError> {
        let file: ToolFile = crate::yaml::from_str(text).map_err(|e| TaskError::Yaml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        file.into_tool().map_err(|e| e.in_file(path, ""))
    }

    /// Read a tool file.
    pub fn load(path: &Path) -> Result<Tool, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Tool::from_yaml(&text, path)
    }

    /// Load a tool by name (`config/tools/<name>.yaml`) or by path.
    pub fn load_named(name_or_path: &str) -> Result<Tool, TaskError> {
        Tool::load(&resolve_tool(name_or_path, None)?)
    }
}

/// The tools directory: `<config>/tools` (where it is expected when no config directory is found:
/// see [`crate::data_dir::located_or_expected`]).
pub fn tools_dir() -> PathBuf {
    crate::data_dir::located_or_expected(crate::data_dir::DataDir::Config).join("tools")
}

/// Names of the tools in [`tools_dir`] (file stems of `*.yaml`), sorted.
pub fn list_tools() -> Vec<String> {
    config_dir()
        .map(|d| super::procedure::yaml_stems(&d.join("tools")))
        .unwrap_or_default()
}

/// Find a tool file: an existing path (relative paths are tried against `relative_to` first, then the
/// working directory), else `tools_dir()/<name>.yaml`.
pub fn resolve_tool(name_or_path: &str, relative_to: Option<&Path>) -> Result<PathBuf, TaskError> {
    let p = Path::new(name_or_path);
    let looks_like_path = name_or_path.contains('/') || name_or_path.ends_with(".yaml");
    if looks_like_path {
        if let Some(base) = relative_to.filter(|_| p.is_relative()) {
            if base.join(p).is_file() {
                return Ok(base.join(p));
            }
        }
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
    } else {
        let candidate = config_dir()?
            .join("tools")
            .join(format!("{name_or_path}.yaml"));
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    let known = list_tools();
    Err(TaskError::UnknownTool {
        name: name_or_path.to_string(),
        known: if known.is_empty() {
            format!("none in {}", config_dir()?.join("tools").display())
        } else {
            known.join(", ")
        },
    })
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum KindName {
    Endoscope,
    Wristed,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ToolFile {
    name: String,
    kind: KindName,
    shaft_length: f64,
    insertion_range: [f64; 2],
    eps_rcm: f64,
    #[serde(default)]
    view_angle_deg: Option<f64>,
    #[serde(default)]
    roll_free: Option<bool>,
    #[serde(default)]
    wrist: Option<WristFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WristFile {
    pitch_to_yaw: f64,
    yaw_to_roll: f64,
    roll_to_tip: f64,
    limits_deg: LimitsFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsFile {
    pitch: [f64; 2],
    yaw: [f64; 2],
    roll: [f64; 2],
}

impl ToolFile {
    fn into_tool(self) -> Result<Tool, TaskError> {
        if self.name.trim().is_empty() {
            return Err(TaskError::param("name", "must not be empty"));
        }
        let shaft_length = finite("shaft_length", self.shaft_length)?;
        if shaft_length <= 0.0 {
            return Err(TaskError::param(
                "shaft_length",
                format!("must be positive, got {shaft_length}"),
            ));
        }
        let [s0, s1] = self.insertion_range;
        finite("insertion_range", s0)?;
        finite("insertion_range", s1)?;
        if !(0.0 <= s0 && s0 < s1 && s1 <= shaft_length) {
            return Err(TaskError::param(
                "insertion_range",
                format!(
                    "[{s0}, {s1}] must satisfy 0 <= s_min < s_max <= shaft_length ({shaft_length})"
                ),
            ));
        }
        let eps_rcm = finite("eps_rcm", self.eps_rcm)?;
        if eps_rcm <= 0.0 {
            return Err(TaskError::param(
                "eps_rcm",
                format!("must be positive, got {eps_rcm}"),
            ));
        }
        let kind = match self.kind {
            KindName::Endoscope => {
                if self.wrist.is_some() {
                    return Err(TaskError::param(
                        "wrist",
                        "an endoscope has no wrist (remove the field or use kind: wristed)",
                    ));
                }
                let deg = finite("view_angle_deg", self.view_angle_deg.unwrap_or(0.0))?;
                if deg.abs() >= 90.0 {
                    return Err(TaskError::param(
                        "view_angle_deg",
                        format!("must be within (-90, 90), got {deg}"),
                    ));
                }
                let roll_free = self.roll_free.unwrap_or(false);
                if roll_free && deg != 0.0 {
                    return Err(TaskError::param(
                        "roll_free",
                        format!(
                            "only a 0° scope can roll freely (rolling a {deg}° scope changes where it looks)"
                        ),
                    ));
                }
                ToolKind::Endoscope {
                    view_angle: deg.to_radians(),
                    roll_free,
                }
            }
            KindName::Wristed => {
                if self.view_angle_deg.is_some() {
                    return Err(TaskError::param(
                        "view_angle_deg",
                        "only an endoscope has a view angle",
                    ));
                }
                if self.roll_free.is_some() {
                    return Err(TaskError::param(
                        "roll_free",
                        "only an endoscope has this flag (a wristed tool's roll is always free)",
                    ));
                }
                let Some(w) = self.wrist else {
                    return Err(TaskError::param(
                        "wrist",
                        "missing: a wristed tool needs its wrist",
                    ));
                };
                ToolKind::Wristed(w.into_wrist()?)
            }
        };
        Ok(Tool {
            name: self.name,
            shaft_length,
            insertion_range: [s0, s1],
            eps_rcm,
            kind,
        })
    }
}

impl WristFile {
    fn into_wrist(self) -> Result<Wrist, TaskError> {
        let len = |field: &str, v: f64| -> Result<f64, TaskError> {
            let v = finite(field, v)?;
            if v < 0.0 {
                return Err(TaskError::param(
                    field,
                    format!("must not be negative, got {v}"),
                ));
            }
            Ok(v)
        };
        let pitch_to_yaw = len("wrist.pitch_to_yaw", self.pitch_to_yaw)?;
        let yaw_to_roll = len("wrist.yaw_to_roll", self.yaw_to_roll)?;
        let roll_to_tip = len("wrist.roll_to_tip", self.roll_to_tip)?;
        let mut lower = [0.0; WRIST_DOF];
        let mut upper = [0.0; WRIST_DOF];
        let limits = [
            ("pitch", self.limits_deg.pitch),
            ("yaw", self.limits_deg.yaw),
            ("roll", self.limits_deg.roll),
        ];
        for (i, (joint, [lo, hi])) in limits.into_iter().enumerate() {
            let field = format!("wrist.limits_deg.{joint}");
            finite(&field, lo)?;
            finite(&field, hi)?;
            // Pitch and yaw beyond ±180° would alias; roll may wind further.
            let bound = if joint == "roll" { 720.0 } else { 180.0 };
            if !(lo <= hi && lo >= -bound && hi <= bound) {
                return Err(TaskError::param(
                    field,
                    format!("[{lo}, {hi}] must satisfy -{bound} <= lo <= hi <= {bound}"),
                ));
            }
            lower[i] = lo.to_radians();
            upper[i] = hi.to_radians();
        }
        Ok(Wrist {
            pitch_to_yaw,
            yaw_to_roll,
            roll_to_tip,
            lower,
            upper,
        })
    }
}
